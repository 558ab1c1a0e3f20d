"""The joint streamer's guarantees, without sockets: every emitted set-point within the joint
velocity, acceleration and jerk limits and under the TCP cap (finite differences, as the
controller checks them), a target reached, a stale target or a stop braked to rest, refused
targets counted and leaving the previous target."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from vfal.kinematics import Chain, load_crx10ia_l
from vfal.safety.jerk_limiter import AxisLimits
from vfal.safety.joint_streamer import AT_REST_RAD_S, JointStreamer
from vfal.spatial import Pose

SPEC = load_crx10ia_l()
CHAIN = Chain(SPEC, Pose.identity())
DT = SPEC.cycle_s  # 8 ms
# The controller's threshold tables at the Stream Motion client's 0.95 margin.
LIM = AxisLimits(SPEC.velocity_rad_s, SPEC.acceleration_rad_s2, SPEC.jerk_rad_s3).scaled(0.95)
TCP_CAP_M_S = 0.25  # a cell's collaborative cap, below the controller's 0.71 m/s at the margin
TIMEOUT_S = 0.05  # the client's default command_timeout_s
Q0 = np.deg2rad([0.0, 10.0, -20.0, 0.0, -80.0, 0.0])  # mid-workspace, tool down, non-singular
# Float rounding of the finite differences (a third difference at 8 ms multiplies a 1e-16 rad
# rounding by 2e6); the tracker's bounds themselves are exact.
REL_TOL = 1e-9


class ScriptedClock:
    """A monotonic time base the test moves by hand [s]."""

    def __init__(self) -> None:
        self.t_s = 0.0

    def __call__(self) -> float:
        return self.t_s


def make_streamer(
    clock: ScriptedClock, tcp_cap_m_s: float = TCP_CAP_M_S, q_start_rad: np.ndarray = Q0
) -> JointStreamer:
    return JointStreamer(
        CHAIN,
        LIM,
        tcp_cap_m_s,
        DT,
        q_start_rad,
        tau_position_s=0.064,  # the client's defaults
        tau_velocity_s=0.016,
        target_timeout_s=TIMEOUT_S,
        monotonic_s=clock,
    )


def run(
    streamer: JointStreamer,
    clock: ScriptedClock,
    steps: int,
    *,
    retarget: Callable[[], object] | None = None,
) -> list[np.ndarray]:
    """``steps`` set-points, the clock one cycle on before each; ``retarget()`` (if given) is
    called before each step, as the runtime's thread sets a target once per cycle."""
    out = []
    for _ in range(steps):
        clock.t_s += DT
        if retarget is not None:
            retarget()
        out.append(streamer.advance(clock.t_s, stopping=False).state.position)
    return out


def assert_within_limits(q_rad: list[np.ndarray], tcp_cap_m_s: float) -> dict[str, float]:
    """Checks every step of a stream that starts at rest at ``Q0``; returns the largest
    |v|, |a|, |j| and TCP speed over their limits."""
    q = np.array([Q0, Q0, Q0, *q_rad])  # at rest before the first step: v = a = 0
    v = np.diff(q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    j = np.diff(a, axis=0) / DT
    p = np.array([CHAIN.fk(x).position_m for x in q])
    tcp = np.linalg.norm(np.diff(p, axis=0), axis=1) / DT
    ratios = {
        "velocity": float(np.max(np.abs(v) / LIM.velocity)),
        "acceleration": float(np.max(np.abs(a) / LIM.acceleration)),
        "jerk": float(np.max(np.abs(j) / LIM.jerk)),
        "tcp": float(np.max(tcp) / tcp_cap_m_s),
    }
    assert max(ratios.values()) <= 1.0 + REL_TOL, ratios
    return ratios


def test_a_joint_target_is_reached_within_every_limit() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock)
    target = Q0 + np.array([0.3, -0.2, 0.25, 0.4, -0.3, 0.5])
    q = run(s, clock, 700, retarget=lambda: s.set_joint_target(target, np.zeros(6)))
    ratios = assert_within_limits(q, TCP_CAP_M_S)
    # 1e-6 rad (0.06 mdeg): settled after 5.6 s (within 1 mrad at 3.8 s, 1 urad at 4.4 s:
    # the joint velocity limits scaled for the TCP cap make the move slow).
    np.testing.assert_allclose(q[-1], target, atol=1e-6)
    assert np.all(np.abs(s.state.velocity) < 1e-5)  # [rad/s], settling
    # The TCP limit bound the move (the joint limits scaled for it): not a vacuous check.
    assert s.stats.tcp_scaled_cycles > 0 and ratios["tcp"] > 0.3
    assert s.stats.command_timeouts == 0


def test_a_pose_target_is_reached_through_ik() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock)
    q_goal = Q0 + np.array([0.1, 0.05, -0.05, 0.1, 0.05, -0.1])
    T_goal = CHAIN.fk(q_goal)
    q = run(s, clock, 400, retarget=lambda: s.set_pose_target(T_goal, np.zeros(6)))
    assert_within_limits(q, TCP_CAP_M_S)
    T = CHAIN.fk(q[-1])
    # The IK's tolerances (1 um, 10 urad) plus the settling left after 3.2 s.
    assert np.linalg.norm(T.position_m - T_goal.position_m) < 2e-6
    assert s.stats.ik_failures == 0 and s.stats.rejected_targets == 0


def test_the_twist_feed_forward_removes_the_tracking_lag() -> None:
    """A target moving along a line at 20 mm/s. With its twist as feed-forward the set-point
    runs exactly one cycle ahead (each step starts from the previous set-point, aims at the
    target's current pose and moves on at the target's speed). Without, the position loop
    alone has to make the speed, and near the target it is bounded by the braking speed,
    v = e J / A_b for small e (A_b = A / 2): a lag of about speed * A / (2 J) = 2.1 mm
    (A / J = 0.214 s on every joint of the CRX tables)."""
    speed_m_s = 0.02
    direction = np.array([0.0, 1.0, 0.0])
    twist = np.concatenate([speed_m_s * direction, np.zeros(3)])
    T0 = CHAIN.fk(Q0)
    offsets_m = {}
    for feed_forward in (True, False):
        clock = ScriptedClock()
        s = make_streamer(clock)

        def retarget(s: JointStreamer = s, clock: ScriptedClock = clock, ff: bool = feed_forward):
            T = Pose(T0.position_m + speed_m_s * clock.t_s * direction, T0.rotation)
            assert s.set_pose_target(T, twist if ff else np.zeros(6))

        q = run(s, clock, 150, retarget=retarget)  # 1.2 s: the loops settle in ~0.3 s
        assert_within_limits(q, TCP_CAP_M_S)
        p_target = T0.position_m + speed_m_s * clock.t_s * direction
        offsets_m[feed_forward] = CHAIN.fk(q[-1]).position_m - p_target
    # 5 um: the IK's 1 um tolerance and the joint-to-TCP map's curvature (1 um measured).
    np.testing.assert_allclose(offsets_m[True], speed_m_s * DT * direction, atol=5e-6)
    # 5 %: the braking speed's square root over the 2 mm, less the one cycle of lead
    # (measured 0.99 of the linear figure).
    lag_m = speed_m_s * 0.5 * float(LIM.acceleration[0] / LIM.jerk[0])
    assert -offsets_m[False] @ direction == pytest.approx(lag_m, rel=0.05)


def test_a_stale_target_brakes_to_rest_short_of_it() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock)
    target = Q0 + 0.5
    q = run(s, clock, 40, retarget=lambda: s.set_joint_target(target, np.zeros(6)))
    assert np.max(np.abs(s.state.velocity)) > 0.05  # under way [rad/s]
    q += run(s, clock, 150)  # the runtime went quiet
    assert_within_limits(q, TCP_CAP_M_S)
    assert np.all(np.abs(s.state.velocity) < AT_REST_RAD_S)
    assert np.all(np.abs(q[-1] - target) > 0.1)  # stopped, not tracking [rad]
    # Counted once per stale step: all but the first 6 (48 ms <= TIMEOUT_S < 56 ms).
    assert s.stats.command_timeouts == 150 - 6


def test_stopping_brakes_to_rest_and_is_done_once_at_rest() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock)
    target = Q0 - 0.5
    q = run(s, clock, 60, retarget=lambda: s.set_joint_target(target, np.zeros(6)))
    done = []
    for _ in range(200):
        clock.t_s += DT
        step = s.advance(clock.t_s, stopping=True)
        q.append(step.state.position)
        done.append(step.done)
        if step.done:
            break
    assert_within_limits(q, TCP_CAP_M_S)
    assert done[-1] and not any(done[:-1])  # done first at the step that came to rest
    assert np.all(np.abs(s.state.velocity) < AT_REST_RAD_S)
    assert len(done) > 10  # it had to brake from speed, not stop dead
    assert s.stats.command_timeouts == 0  # stale while stopping is not a timeout


@pytest.mark.parametrize("seed", range(4))
def test_the_tcp_never_passes_a_low_cap(seed: int) -> None:
    """Random joint jumps and pose targets with large feed-forward twists under a 100 mm/s
    cap: the finite difference of FK never exceeds it."""
    rng = np.random.default_rng(seed)
    cap_m_s = 0.1
    clock = ScriptedClock()
    s = make_streamer(clock, tcp_cap_m_s=cap_m_s)
    T0 = CHAIN.fk(Q0)
    q = []
    for _ in range(8):
        if rng.random() < 0.5:
            target = Q0 + rng.uniform(-0.4, 0.4, 6)
            twist = rng.uniform(-1.0, 1.0, 6)
            q += run(s, clock, 40, retarget=lambda t=target, w=twist: s.set_joint_target(t, w))
        else:
            T = Pose(T0.position_m + rng.uniform(-0.1, 0.1, 3), T0.rotation)
            twist = np.concatenate([rng.uniform(-1.0, 1.0, 3), rng.uniform(-2.0, 2.0, 3)])
            q += run(s, clock, 40, retarget=lambda T=T, w=twist: s.set_pose_target(T, w))
    ratios = assert_within_limits(q, cap_m_s)
    assert ratios["tcp"] > 0.5, ratios  # the cap was approached, so it was tested


def test_refused_targets_are_counted_and_leave_the_previous_one() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock)
    target = Q0 + 0.1
    assert s.set_joint_target(target, np.zeros(6))
    T = CHAIN.fk(Q0)
    far = Pose(np.array([5.0, 0.0, 0.0]), T.rotation)  # 5 m away: beyond the 1.4 m reach
    assert not s.set_pose_target(Pose(np.array([np.nan, 0.0, 0.0]), T.rotation), np.zeros(6))
    assert not s.set_pose_target(T, np.array([0.0, 0.0, np.inf, 0.0, 0.0, 0.0]))
    assert not s.set_pose_target(T, np.zeros(5))
    assert not s.set_pose_target(far, np.zeros(6))
    assert not s.set_joint_target(np.full(6, np.nan), np.zeros(6))
    assert not s.set_joint_target(np.zeros(5), np.zeros(6))
    assert not s.set_joint_target(Q0, np.full(6, np.inf))
    assert (s.stats.rejected_targets, s.stats.ik_failures) == (6, 1)
    # Refused targets do not keep the stream alive: the accepted one goes stale on time.
    q = run(s, clock, round(TIMEOUT_S / DT))
    assert s.stats.command_timeouts == 0
    q += run(s, clock, 1)
    assert s.stats.command_timeouts == 1
    # ... and it is still the one tracked once the runtime sends it again.
    q += run(s, clock, 400, retarget=lambda: s.set_joint_target(target, np.zeros(6)))
    assert_within_limits(q, TCP_CAP_M_S)
    np.testing.assert_allclose(q[-1], target, atol=1e-6)  # settled [rad], as above


def test_joint_targets_are_clipped_to_the_joint_range() -> None:
    clock = ScriptedClock()
    s = make_streamer(clock, q_start_rad=SPEC.upper_rad - 0.05)
    beyond = SPEC.upper_rad + 0.5
    q = run(s, clock, 500, retarget=lambda: s.set_joint_target(beyond, np.zeros(6)))
    # 1e-6 rad: the settling left after 4 s; the target itself is the range's end.
    assert np.all(np.array(q) <= SPEC.upper_rad + 1e-6)
    np.testing.assert_allclose(q[-1], SPEC.upper_rad, atol=1e-6)


@pytest.mark.parametrize(
    ("field", "kw"),
    [
        ("tcp_cap_m_s", {"tcp_cap_m_s": 0.0}),
        ("dt_s", {"dt_s": -DT}),
        ("tau_position_s", {"tau_position_s": np.nan}),
        ("target_timeout_s", {"target_timeout_s": 0.0}),
        ("q_start_rad", {"q_start_rad": np.zeros(5)}),
        ("q_start_rad", {"q_start_rad": np.full(6, np.nan)}),
        ("limits", {"limits": AxisLimits(np.ones(5), np.ones(5), np.ones(5))}),
    ],
)
def test_bad_arguments_are_refused_by_name(field: str, kw: dict[str, object]) -> None:
    args: dict[str, object] = {
        "limits": LIM,
        "tcp_cap_m_s": TCP_CAP_M_S,
        "dt_s": DT,
        "q_start_rad": Q0,
        "tau_position_s": 0.064,
        "tau_velocity_s": 0.016,
        "target_timeout_s": TIMEOUT_S,
    } | kw
    with pytest.raises(ValueError, match=field):
        JointStreamer(CHAIN, **args)  # type: ignore[arg-type]
