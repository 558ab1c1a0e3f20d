"""The per-cycle controller closed loop against the synthetic cell: the stages, tracking a moving
hole with latency, both recoveries, bad input and determinism."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from vfal.control import Event, Stage, TargetObservation, VFALController, method_config
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench

from .synthetic_cell import (
    Record,
    SyntheticCell,
    run_closed_loop,
    stage_sequence,
)

NOMINAL = [
    Stage.WAIT_TARGET,
    Stage.APPROACH,
    Stage.DESCEND,
    Stage.CONTACT,
    Stage.INSERT,
    Stage.COMPLETE,
    Stage.LIFT,
    Stage.DONE,
]


def _events(records: list[Record]) -> list[Event]:
    return [e for r in records for e in sorted(r.cmd.events)]


def _all_commands_finite(records: list[Record]) -> bool:
    return all(
        r.cmd.T_base_tool_target.is_finite() and np.all(np.isfinite(r.cmd.twist_base_tool_terminal))
        for r in records
    )


def test_vfal_inserts_into_a_static_hole() -> None:
    cell = SyntheticCell()
    records = run_closed_loop(VFALController(method_config("vfal")), cell)
    assert stage_sequence(records) == NOMINAL
    complete = next(r for r in records if r.cmd.stage is Stage.COMPLETE)
    assert complete.cmd.info.fin_peaks == 8  # one per fin of the synthetic nut
    # The chamfer centres a static nut to within its own force balance: well under 0.5 mm.
    assert np.linalg.norm(complete.offset_in_hole_m[:2]) < 0.5e-3
    # Completed past the last fin (8 x 1.5 mm) on the seat.
    assert complete.offset_in_hole_m[2] > 12e-3
    # Lifted by the configured height above the completion depth (within one lift step).
    lift = method_config("vfal").insertion.lift_height_m
    assert cell.offset_in_hole()[2] == pytest.approx(complete.offset_in_hole_m[2] - lift, abs=2e-4)
    assert _all_commands_finite(records)


def test_vfal_follows_a_moving_hole_seen_late() -> None:
    v = np.array([0.01, 0.005, 0.0])  # 11 mm/s, latency 75 ms: an uncompensated lag of 0.8 mm
    cell = SyntheticCell(hole_velocity_m_s=v, vision_noise_m=0.3e-3, seed=3)
    records = run_closed_loop(VFALController(method_config("vfal")), cell)
    assert stage_sequence(records) == NOMINAL
    insert = [r for r in records if r.cmd.stage is Stage.INSERT]
    lateral = np.array([np.linalg.norm(r.offset_in_hole_m[:2]) for r in insert])
    # Stays engaged (capture radius 2.5 mm) with sub-millimetre lateral error throughout.
    assert lateral.max() < 1.0e-3
    # Terminal velocity of each contact cycle = the filter's hole velocity: converged to within
    # 1 mm/s (noise 0.3 mm at 20 Hz) once the filter has seen ~1 s of the motion.
    late = np.array([r.cmd.twist_base_tool_terminal[:3] for r in insert[len(insert) // 2 :]])
    # Laterally the hole's velocity; along the hole axis (world -z here) the hole's plus the
    # insertion speed on cycles that go deeper, which the z normalisation makes all but a few.
    np.testing.assert_allclose(late.mean(axis=0)[:2], v[:2], atol=1e-3)
    assert -0.0051 <= late.mean(axis=0)[2] <= 0.0


@pytest.mark.parametrize("kind", ["flagged_lost", "silent"])
def test_lost_tracking_retreats_and_reacquires(kind: str) -> None:
    gap = ((0.3, 3.3),)  # 3 s: long enough to reach the safe pose (50 mm at 20 mm/s) and hold
    cell = (
        SyntheticCell(vision_lost=gap)
        if kind == "flagged_lost"
        else SyntheticCell(vision_dropped=gap)
    )
    ctl = VFALController(method_config("vfal"))
    records = run_closed_loop(ctl, cell)
    seq = stage_sequence(records)
    assert seq[-1] is Stage.DONE
    assert Stage.RETREAT in seq and seq[seq.index(Stage.RETREAT) + 1] is Stage.APPROACH
    events = _events(records)
    assert events.count(Event.TRACKING_LOST) == 1 and events.count(Event.TRACKING_REACQUIRED) == 1
    assert ctl.stages.retreats == 1 and ctl.stages.retries == 0
    # The retreat rises along base +z (tool -z) at the lift speed to the safe pose and holds.
    retreat = [r for r in records if r.cmd.stage is Stage.RETREAT]
    z = np.array([r.cmd.T_base_tool_target.position_m[2] for r in retreat])
    cfg = method_config("vfal")
    assert np.all(np.diff(z) >= -1e-12)
    assert np.diff(z).max() == pytest.approx(cfg.insertion.lift_speed_m_s * 0.008, rel=1e-9)
    assert z.max() - z[0] == pytest.approx(cfg.recovery.retreat_height_m, abs=2e-4)
    xy = np.array([r.cmd.T_base_tool_target.position_m[:2] for r in retreat])
    np.testing.assert_allclose(xy, np.broadcast_to(xy[0], xy.shape), atol=1e-12)  # straight up


def test_jam_lifts_and_retries_then_succeeds() -> None:
    cell = SyntheticCell(vision_bias_m=np.array([4e-3, 0.0, 0.0]))  # misses the 2.5 mm capture
    ctl = VFALController(method_config("vfal"))

    def unbias_after_first_jam(k: int, c: SyntheticCell, s: ToolState, w: Wrench | None):  # type: ignore[no-untyped-def]
        if ctl.stages.stage is Stage.RECOVERY_LIFT:
            c.vision_bias_m = np.zeros(3)
        return s, w

    records = run_closed_loop(ctl, cell, hook=unbias_after_first_jam)
    seq = stage_sequence(records)
    assert seq[-1] is Stage.DONE
    events = _events(records)
    assert events.count(Event.JAM) == 1 and events.count(Event.RETRY) == 1
    assert ctl.stages.retries == 1
    jam = next(r for r in records if Event.JAM in r.cmd.events)
    # Flagged when the smoothed push force passed |F_hat_max| = 25 N, before F_max = 30 N.
    assert jam.cmd.info.fin_peaks == 0
    assert next(r for r in records if r.cmd.stage is Stage.COMPLETE).cmd.info.fin_peaks == 8


def test_persistent_jam_exhausts_bounded_retries() -> None:
    base = method_config("vfal")
    cfg = base.model_copy(update={"recovery": base.recovery.model_copy(update={"max_retries": 2})})
    ctl = VFALController(cfg)
    records = run_closed_loop(ctl, SyntheticCell(vision_bias_m=np.array([4e-3, 0.0, 0.0])))
    assert records[-1].cmd.stage is Stage.FAILED
    events = _events(records)
    assert events.count(Event.JAM) == 3 and events.count(Event.RETRY) == 2
    assert events.count(Event.RETRIES_EXHAUSTED) == 1 and ctl.stages.retries == 2
    assert Stage.COMPLETE not in stage_sequence(records)


def test_a_stalled_insertion_ends_at_the_insert_time_out_and_retries() -> None:
    # A contact that neither completes nor jams: the sensor reads a steady 5 N push (below
    # |F_hat_max| = 25 N, no fin peak) whenever the controller is in contact. With the paper's
    # machine the task would stay in INSERT; with a 0.4 s time-out each attempt lifts after
    # exactly 50 cycles in contact, and the retries are bounded as for a jam.
    base = method_config("vfal")
    rec = base.recovery.model_copy(update={"max_retries": 1, "insert_timeout_s": 0.4})
    ctl = VFALController(base.model_copy(update={"recovery": rec}))
    push = np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])

    def steady_push(k: int, c: SyntheticCell, s: ToolState, w: Wrench | None):  # type: ignore[no-untyped-def]
        if ctl.stages.stage in (Stage.CONTACT, Stage.INSERT):
            return s, Wrench(c.t_s, push)
        return s, w

    records = run_closed_loop(ctl, SyntheticCell(), hook=steady_push)
    assert records[-1].cmd.stage is Stage.FAILED
    events = _events(records)
    assert events.count(Event.INSERT_TIMEOUT) == 2 and events.count(Event.RETRY) == 1
    assert events.count(Event.JAM) == 0 and Stage.COMPLETE not in stage_sequence(records)
    in_contact = [r.cmd.stage in (Stage.CONTACT, Stage.INSERT) for r in records]
    runs = [len(list(g)) for key, g in itertools.groupby(in_contact) if key]
    assert runs == [50, 50]  # 0.4 s / 8 ms per attempt


def test_bad_input_never_becomes_motion_and_recovers() -> None:
    cell = SyntheticCell()
    ctl = VFALController(method_config("vfal"))
    bad: dict[int, str] = {}

    def corrupt(k: int, c: SyntheticCell, s: ToolState, w: Wrench | None):  # type: ignore[no-untyped-def]
        if ctl.stages.stage is Stage.INSERT and not bad:
            for j, kind in enumerate(["nan_wrench", "none_wrench", "inf_wrench", "nan_pose"]):
                bad[k + 2 * j] = kind  # every other cycle, good cycles in between
        kind = bad.get(k)
        if kind == "nan_wrench" and w is not None:
            w = Wrench(w.time_s, np.full(6, np.nan))
        elif kind == "none_wrench":
            w = None
        elif kind == "inf_wrench" and w is not None:
            w = Wrench(w.time_s, np.array([0, 0, -np.inf, 0, 0, 0]))
        elif kind == "nan_pose":
            s = ToolState(
                s.time_s, Pose(np.array([np.nan, 0, 0]), s.T_base_tool.rotation), s.twist_base_tool
            )
        return s, w

    records = run_closed_loop(ctl, cell, hook=corrupt)
    assert stage_sequence(records) == NOMINAL  # the faults did not derail the task
    assert _all_commands_finite(records)
    for k, kind in bad.items():
        r, prev = records[k], records[k - 1]
        assert r.cmd.info.faulted
        assert (Event.FAULT_POSE if kind == "nan_pose" else Event.FAULT_WRENCH) in r.cmd.events
        # Held: exactly the last safe target, zero terminal velocity, same stage.
        np.testing.assert_array_equal(
            r.cmd.T_base_tool_target.position_m, prev.cmd.T_base_tool_target.position_m
        )
        np.testing.assert_array_equal(r.cmd.twist_base_tool_terminal, np.zeros(6))
        assert r.cmd.stage is prev.cmd.stage
        assert Event.FAULT_CLEARED in records[k + 1].cmd.events
        assert not records[k + 1].cmd.info.faulted


def test_first_cycle_with_nonfinite_pose_raises() -> None:
    ctl = VFALController()
    state = ToolState(0.0, Pose(np.array([np.nan, 0, 0]), np.eye(3)), np.zeros(6))
    with pytest.raises(RuntimeError, match="no safe pose"):
        ctl.step(0.0, state, Wrench(0.0, np.zeros(6)), [])


def test_misshaped_inputs_raise_at_the_boundary() -> None:
    ctl = VFALController()
    good = ToolState(0.0, Pose.identity(), np.zeros(6))
    with pytest.raises(ValueError, match=r"twist_base_tool: expected shape \(6,\)"):
        ctl.step(0.0, ToolState(0.0, Pose.identity(), np.zeros(5)), Wrench(0.0, np.zeros(6)))
    with pytest.raises(ValueError, match="wrench_tool: expected shape"):
        ctl.step(0.0, good, Wrench(0.0, np.zeros(5)))
    with pytest.raises(ValueError, match="position_m: expected shape"):
        TargetObservation(0.0, 0.05, Pose(np.zeros(2), np.eye(3)))


def test_same_inputs_same_trajectory() -> None:
    def run() -> np.ndarray:
        cell = SyntheticCell(
            hole_velocity_m_s=np.array([0.008, 0.0, 0.0]), vision_noise_m=5e-4, seed=9
        )
        rec = run_closed_loop(VFALController(method_config("vfal")), cell)
        return np.array(
            [
                np.concatenate(
                    [r.cmd.T_base_tool_target.position_m, r.cmd.twist_base_tool_terminal]
                )
                for r in rec
            ]
        )

    a, b = run(), run()
    assert a.shape == b.shape and np.array_equal(a, b)


def test_stale_and_out_of_order_observations_reach_the_events() -> None:
    ctl = VFALController()
    state = ToolState(0.0, Pose(np.array([0.5, 0.0, 0.2]), np.eye(3)), np.zeros(6))
    hole = Pose(np.array([0.5, 0.0, 0.1]), np.eye(3))
    cmd = ctl.step(1.0, state, Wrench(1.0, np.zeros(6)), [TargetObservation(0.2, 0.3, hole)])
    assert Event.OBSERVATION_STALE in cmd.events  # 0.8 s old > stale_age_s = 0.5 s
    assert cmd.stage is Stage.WAIT_TARGET
    cmd = ctl.step(1.04, state, Wrench(1.04, np.zeros(6)), [TargetObservation(0.9, 1.0, hole)])
    assert cmd.stage is Stage.APPROACH
    # Arrive out of order: 1.0 before 0.95; the later arrival is folded in at its capture time.
    late = [TargetObservation(1.0, 1.07, hole), TargetObservation(0.95, 1.08, hole)]
    cmd = ctl.step(1.08, state, Wrench(1.08, np.zeros(6)), late)
    assert not cmd.events & {Event.OBSERVATION_STALE, Event.OBSERVATION_REJECTED}
    assert ctl.filter.health(1.08).n_out_of_order == 1


def test_wrench_sign_convention_of_the_cell() -> None:
    # The synthetic cell itself follows the project convention (guards the tests above).
    cell = dataclasses.replace(SyntheticCell(), tool_offset_m=np.array([0.0, 0.0, 0.0]))
    cell.tool = Pose(cell.hole(0.0).position_m + np.array([0.0, 0.0, -1e-3]), cell.tool.rotation)
    assert cell.wrench().wrench_tool[2] < 0.0  # 1 mm into the hole (base -z): pushing in
    assert math.isclose(cell.offset_in_hole()[2], 1e-3)


def test_insertion_advances_at_the_capped_speed_relative_to_the_hole() -> None:
    v = np.array([0.01, 0.0, 0.0])
    records = run_closed_loop(
        VFALController(method_config("vfal")), SyntheticCell(hole_velocity_m_s=v)
    )
    depth = np.array([r.offset_in_hole_m[2] for r in records if r.cmd.stage is Stage.INSERT])
    step = method_config("vfal").insertion.insert_speed_m_s * 0.008
    # The z normalisation: every decision goes one insertion step deeper relative to the moving
    # hole (the prior always asks to go deeper); 1 % covers the tilt the rotation control adds.
    np.testing.assert_allclose(np.diff(depth)[1:], step, rtol=0.01)


def test_hole_estimate_is_the_filters_prediction_and_none_when_lost() -> None:
    from scipy.spatial.transform import Rotation as _R

    c = VFALController()
    assert c.hole_estimate(0.0) is None  # no estimate yet
    R = _R.from_rotvec([3.0, 0.1, 0.0]).as_matrix()
    for k in range(5):  # a hole moving at 20 mm/s along base x, seen at 20 Hz
        t = 0.05 * k
        T = Pose(np.array([0.6 + 0.02 * t, 0.0, 0.1]), R)
        c.filter.add(TargetObservation(t, t + 0.01, T), t + 0.01)
    pred = c.filter.predict(0.21)
    got = c.hole_estimate(0.21)
    assert got is not None
    # The unsmoothed prediction (1e-12: the same floats through two routes to the rotation).
    np.testing.assert_allclose(got.position_m, pred.position_m, atol=1e-12)
    np.testing.assert_allclose(got.rotation, pred.rotation, atol=1e-12)
    c.filter.add(TargetObservation(0.22, 0.23, Pose.identity(), lost=True), 0.23)
    assert c.hole_estimate(0.23) is None  # the estimator flagged the hole lost
