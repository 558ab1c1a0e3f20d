"""The named methods: each is what the paper's list says, and each runs a task to the end."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydantic import ValidationError
from tests.model_dumps import differing_paths

from vfal.control import (
    METHODS,
    Stage,
    VFALController,
    method_config,
    method_names,
    method_problem,
    parse_method,
)
from vfal.control.config import ContactPolicy, ControllerConfig, TerminalVelocity
from vfal.control.lml import prior_G

from .synthetic_cell import SyntheticCell, run_closed_loop, stage_sequence

PAPER_METHODS = {
    "vision",
    "admittance",
    "online_learning",
    "sync_vfal",
    "vfal",
    "vfal_no_online_learning",
    "high_frequency_controller",
    "vfal_adaptive",
}
# The recovery and the axial floor moved between the paper's methods.
FAIR_ABLATIONS = {
    "vfal_no_jam_recovery",
    "admittance_jam_recovery",
    "online_learning_jam_recovery",
    "online_learning_no_axial_floor",
    "vfal_no_axial_floor",
}
# This project's method and the ablations that each remove one of its ingredients.
PLUS_METHODS = {
    "vfal_plus",
    "vfal_plus_retreat",
    "vfal_plus_no_relief",
    "vfal_plus_slow_twist",
    "vfal_plus_steady_filter",
    "vfal_plus_slow_insert",
    "vfal_plus_no_search",
    "vfal_plus_no_tracking",
}


def test_the_papers_list_is_complete() -> None:
    assert set(method_names()) == PAPER_METHODS | FAIR_ABLATIONS | PLUS_METHODS == set(METHODS)


@pytest.mark.parametrize("name", sorted(PAPER_METHODS | FAIR_ABLATIONS | PLUS_METHODS))
def test_every_method_completes_a_static_insertion(name: str) -> None:
    ctl = VFALController(method_config(name))
    records = run_closed_loop(ctl, SyntheticCell())
    seq = stage_sequence(records)
    assert seq[-1] is Stage.DONE and Stage.COMPLETE in seq
    complete = next(r for r in records if r.cmd.stage is Stage.COMPLETE)
    assert complete.cmd.info.fin_peaks == 8


def _insert_records(
    name: str, base: ControllerConfig | None = None, **cell_kw: object
) -> tuple[VFALController, list]:  # type: ignore[type-arg]
    ctl = VFALController(method_config(name, base))
    records = run_closed_loop(ctl, SyntheticCell(**cell_kw))  # type: ignore[arg-type]
    return ctl, [r for r in records if r.cmd.stage is Stage.INSERT]


def test_admittance_keeps_the_prior_and_online_learning_learns() -> None:
    ctl, _ = _insert_records("admittance")
    assert np.array_equal(ctl.model.G, prior_G(ctl.config.lml))
    ctl, _ = _insert_records("online_learning")
    # The fins' stiffness is learnt: the z/u_z entry moved away from the -1 N/mm prior.
    assert abs(ctl.model.G[2, 14] - prior_G(ctl.config.lml)[2, 14]) > 0.05


def test_force_only_methods_hold_the_pre_contact_velocity() -> None:
    v = np.array([0.006, 0.0, 0.0])
    for name in ("admittance", "online_learning"):
        cfg = method_config(name)
        assert cfg.insertion.lambda_reg == 0.0
        assert cfg.method.terminal_velocity is TerminalVelocity.PRE_CONTACT
        # The velocity feed-forward alone (the command shaping of docs/control.md off: no
        # low-pass of the terminal twist, no velocity term from the control u), so that its
        # source is what is tested; the shaping adds to it, tested below.
        plain = ControllerConfig(terminal_velocity_smoothing_s=0.0, contact_velocity_gain_per_s=0.0)
        _, insert = _insert_records(name, plain, hole_velocity_m_s=v)
        twists = np.array([r.cmd.twist_base_tool_terminal for r in insert])
        # One lateral velocity for the whole contact stage: the filter's prediction at
        # contact; along the hole axis (world -z) the insertion speed is added while going in.
        np.testing.assert_array_equal(
            twists[:, :2], np.broadcast_to(twists[0, :2], (len(twists), 2))
        )
        np.testing.assert_allclose(twists[0][:2], v[:2], atol=1e-3)
        speed = method_config(name).insertion.insert_speed_m_s
        assert np.all((np.abs(twists[:, 2]) < 1e-9) | (np.abs(twists[:, 2] + speed) < 1e-3))


def test_contact_terminal_twist_is_feed_forward_plus_the_controls_velocity_term() -> None:
    # Default shaping: the terminal twist is the low-passed feed-forward plus gain * u (lateral
    # and rotational u, task frame N -> base). With the low-pass off, twist - gain * u is the
    # held pre-contact velocity exactly.
    v = np.array([0.006, 0.0, 0.0])
    cfg = ControllerConfig(terminal_velocity_smoothing_s=0.0)
    ctl, insert = _insert_records("admittance", cfg, hole_velocity_m_s=v)
    k = cfg.contact_velocity_gain_per_s
    RN = ctl._N_R
    fb = np.array([RN[:, :2] @ r.cmd.info.u[:2] * (k / 1000.0) for r in insert])
    twists = np.array([r.cmd.twist_base_tool_terminal for r in insert])
    ff = twists[:, :2] - fb[:, :2]
    np.testing.assert_allclose(ff, np.broadcast_to(ff[0], ff.shape), atol=1e-12)
    np.testing.assert_allclose(ff[0], v[:2], atol=1e-3)
    assert np.abs(fb).max() > 0.0  # the term is there


def test_vision_decides_without_force() -> None:
    cfg = method_config("vision")
    assert cfg.method.contact_policy is ContactPolicy.VISION
    _, insert = _insert_records("vision")
    assert all(r.cmd.info.u is None for r in insert)


def test_sync_vfal_decides_once_per_estimate() -> None:
    _, insert = _insert_records("sync_vfal")
    decided = [r for r in insert if r.cmd.info.u is not None]
    assert all(r.n_observations > 0 for r in decided)
    # 20 Hz estimates in 125 Hz cycles: one decision per 6.25 cycles.
    assert len(decided) / len(insert) == pytest.approx(1 / 6.25, rel=0.1)
    # The estimates go through the one latency-compensated filter, in contact too (the
    # paper's Synchronous VFAL has the Kalman filter; methods.py).
    ctl = VFALController(method_config("sync_vfal"))
    assert ctl.config.method.contact_latency_compensation and ctl._contact_filter is ctl.filter


def test_sync_vfal_holds_each_decision_with_its_velocity_term_scaled_to_the_period() -> None:
    # With the terminal-twist low-pass off, a held cycle's twist is its decision's exactly: the
    # reference velocity plus the velocity term gain * dt / T_decision * R_N u.
    v = np.array([0.006, 0.0, 0.0])
    cfg = ControllerConfig(terminal_velocity_smoothing_s=0.0)
    ctl, insert = _insert_records("sync_vfal", cfg, hole_velocity_m_s=v)
    k = cfg.contact_velocity_gain_per_s * cfg.control_period_s / cfg.vision_period_s
    assert k == pytest.approx(1.92)
    RN = ctl._N_R
    decision, held, fb_max = None, 0, 0.0
    for r in insert:
        twist = np.asarray(r.cmd.twist_base_tool_terminal)
        if r.cmd.info.u is not None:
            decision = twist
            fb = RN[:, :2] @ r.cmd.info.u[:2] * (k / 1000.0)
            fb_max = max(fb_max, float(np.abs(fb).max()))
            # 1e-3 m/s: the filter's velocity estimate of the synthetic cell's hole, as in the
            # force-only test above.
            np.testing.assert_allclose(twist[:2] - fb[:2], v[:2], atol=1e-3)
        elif decision is not None:
            np.testing.assert_array_equal(twist, decision)
            held += 1
    assert held > 0.7 * len(insert)  # 5.25 of every 6.25 cycles are held
    assert fb_max > 0.0  # the term is there


@pytest.mark.parametrize("name", ["sync_vfal", "high_frequency_controller", "vfal"])
def test_uncompensated_contact_option_trails_the_target_by_v_times_latency(name: str) -> None:
    """``contact_latency_compensation = False`` (an option no named method uses): a target
    moving at v, seen with latency L: the shared filter predicts it where it is; the contact
    view trails it by about v L (the paper's asynchrony argument)."""
    from vfal.control.target_filter import TargetObservation
    from vfal.spatial import Pose

    v, L = np.array([0.04, 0.0, 0.0]), 0.08
    base = method_config(name)
    cfg = base.model_copy(
        update={"method": base.method.model_copy(update={"contact_latency_compensation": False})}
    )
    ctl = VFALController(cfg)
    for k in range(40):  # 2 s of 20 Hz estimates, no noise
        t_cap = 0.05 * k
        T = Pose(np.array([0.6, 0.0, 0.1]) + v * t_cap, np.eye(3))
        ctl._contact_filter.add(TargetObservation(t_cap, t_cap + L, T), t_cap + L)
        ctl.filter.add(TargetObservation(t_cap, t_cap + L, T), t_cap + L)
    t = 0.05 * 39 + L
    truth = 0.6 + v[0] * t
    shared = ctl.filter.predict(t).position_m[0]
    contact = ctl._contact_filter.predict(t).position_m[0]
    # Noise-free constant velocity: the compensated filter is exact to its settling (< 0.1 mm
    # after 2 s); the uncompensated one folds each pose in L late, so it trails by v L = 3.2 mm
    # (within 20%: its velocity estimate is right, only the timing is off).
    assert abs(shared - truth) < 1e-4
    assert truth - contact == pytest.approx(v[0] * L, rel=0.2)
    for named in METHODS:  # every named method's contact view is the shared filter itself
        vf = VFALController(method_config(named))
        assert vf._contact_filter is vf.filter, named


def test_high_frequency_controller_decides_every_cycle_on_held_force() -> None:
    _, insert = _insert_records("high_frequency_controller")
    assert all(r.cmd.info.u is not None for r in insert)
    cfg = method_config("high_frequency_controller")
    assert cfg.method.force_at_vision_rate and not cfg.method.decide_on_vision


def test_adaptive_lambda_moves_within_its_bounds() -> None:
    _, insert = _insert_records("vfal_adaptive", hole_velocity_m_s=np.array([0.01, 0.0, 0.0]))
    lam = np.array([r.cmd.info.lambda_reg for r in insert])
    cfg = method_config("vfal_adaptive").adaptive_lambda
    assert np.all((lam >= cfg.lambda_min) & (lam <= cfg.lambda_max))
    assert lam.max() - lam.min() > 0.05  # it does adapt along the way
    _, fixed = _insert_records("vfal")
    assert all(r.cmd.info.lambda_reg == 0.1 for r in fixed)  # the paper's value


def test_lambda_is_a_parameter_of_the_regularised_methods_only() -> None:
    for lam in (1.0, 0.1, 0.01):
        assert method_config("vfal", lambda_reg=lam).insertion.lambda_reg == lam
        assert method_config("sync_vfal", lambda_reg=lam).insertion.lambda_reg == lam
    with pytest.raises(ValueError, match="no pose regulariser"):
        method_config("admittance", lambda_reg=0.1)
    with pytest.raises(ValidationError, match=r"lambda_reg[\s\S]*greater than or equal to 0"):
        method_config("vfal", lambda_reg=-0.1)
    with pytest.raises(KeyError, match="unknown method"):
        method_config("lml")


def test_inconsistent_thresholds_fail_at_construction() -> None:
    from vfal.control.config import ControllerConfig, FinPeakConfig, InsertionConfig

    with pytest.raises(ValidationError, match=r"f_hat_max_n=-35\.0 must lie in"):
        ControllerConfig(
            insertion=InsertionConfig(f_max_n=-30.0), fin_peaks=FinPeakConfig(f_hat_max_n=-35.0)
        )
    with pytest.raises(ValidationError, match=r"f_max_n[\s\S]*less than 0"):
        InsertionConfig(f_max_n=30.0)


@pytest.mark.parametrize(
    ("name", "base", "field", "value"),
    [
        ("vfal_no_jam_recovery", "vfal", ("method", "jam_recovery"), False),
        ("admittance_jam_recovery", "admittance", ("method", "jam_recovery"), True),
        ("online_learning_jam_recovery", "online_learning", ("method", "jam_recovery"), True),
        (
            "online_learning_no_axial_floor",
            "online_learning",
            ("insertion", "axial_stiffness_floor_n_per_mm"),
            None,
        ),
        ("vfal_no_axial_floor", "vfal", ("insertion", "axial_stiffness_floor_n_per_mm"), None),
    ],
)
def test_each_fair_ablation_is_its_method_with_one_change(
    name: str, base: str, field: tuple[str, str], value: object
) -> None:
    a, b = method_config(name).model_dump(), method_config(base).model_dump()
    section, key = field
    assert a[section][key] == value != b[section][key]
    a[section][key] = b[section][key]
    a["method"]["name"] = b["method"]["name"]
    assert a == b


# -- variants: NAME[field=value,...] ----------------------------------------------------------


def test_a_variant_parses_to_nested_typed_updates() -> None:
    assert parse_method("vfal") == ("vfal", {})
    name = (
        "vfal_plus[tracker.standoff_m=0.01, insertion.axial_stiffness_floor_n_per_mm=null,"
        "method.jam_recovery=false,contact_tracking.min_fin_peaks=2]"
    )
    base, updates = parse_method(name)
    assert base == "vfal_plus"
    assert updates == {
        "tracker": {"standoff_m": 0.01},
        "insertion": {"axial_stiffness_floor_n_per_mm": None},
        "method": {"jam_recovery": False},
        "contact_tracking": {"min_fin_peaks": 2},
    }
    cfg = method_config(name)  # the values keep their YAML types through validation
    assert cfg.insertion.axial_stiffness_floor_n_per_mm is None
    assert cfg.method.jam_recovery is False and cfg.contact_tracking.min_fin_peaks == 2


def test_a_variant_changes_exactly_its_fields_over_its_method() -> None:
    for name in ("vfal", "vfal_plus", "admittance"):
        base = method_config(name).model_dump()
        variant = method_config(f"{name}[tracker.standoff_m=0.01,insertion.delta_n=2]")
        assert variant.tracker.standoff_m == 0.01 and variant.insertion.delta_n == 2.0
        assert differing_paths(base, variant.model_dump()) == {
            "tracker.standoff_m",
            "insertion.delta_n",
        }
        # Over the method's own settings, not the defaults: VFAL+'s 7.5 mm/s stays.
        assert variant.insertion.insert_speed_m_s == method_config(name).insertion.insert_speed_m_s
    # A field set to the method's own value is the method itself.
    assert method_config("vfal_plus[insertion.insert_speed_m_s=0.0075]") == method_config(
        "vfal_plus"
    )


@pytest.mark.parametrize(
    "name, message",
    [
        ("lml[tracker.standoff_m=0.01]", "unknown method 'lml'"),
        ("telepathy", "unknown method 'telepathy'"),
        (
            "vfal[tracker.standoff_m=-1]",
            r"tracker\.standoff_m = -1: Input should be greater than 0",
        ),
        ("vfal[tracker.standof_m=0.01]", r"tracker\.standof_m = 0\.01: unknown field"),
        ("vfal[tracker.standoff_m]", r"expected FIELD=VALUE, got 'tracker\.standoff_m'"),
        ("vfal[tracker.standoff_m=0.01,tracker.standoff_m=0.02]", "set twice"),
        ("vfal[tracker=1,tracker.standoff_m=0.02]", "set twice"),
        ("vfal[insertion.lambda_reg={a: 1}]", "not a scalar"),
    ],
)
def test_a_bad_method_name_is_refused_naming_what_is_wrong(name: str, message: str) -> None:
    problem = method_problem(name)
    assert problem is not None
    assert re.search(message, problem), problem
    with pytest.raises((KeyError, ValueError)):
        method_config(name)
    assert method_problem("vfal_plus[tracker.standoff_m=0.01]") is None


def test_a_variant_that_repeats_its_method_runs_the_same_trial() -> None:
    from vfal.runtime import run_trial
    from vfal.scenario import load_scenario

    scn = load_scenario("1d")
    a = run_trial(scn, "vfal", 3).to_json()
    b = run_trial(scn, "vfal[insertion.lambda_reg=0.1]", 3).to_json()
    assert b["method"] == "vfal[insertion.lambda_reg=0.1]"
    for key in ("success", "failure_reason", "wrench_mse", "duration_s", "fin_peaks"):
        assert a[key] == b[key]  # the same configuration: the same trial, bit for bit
