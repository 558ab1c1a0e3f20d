"""The readable force-insert decision (vfal.control.insertion_step) against the controller's
fast path, on the inputs of real insertion cycles of the synthetic cell."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from vfal.control import ControllerConfig, VFALController, method_config
from vfal.control.config import TerminalVelocity
from vfal.control.insertion_step import (
    DEG_TO_RAD,
    HoleEstimate,
    blend_contact_command,
    executed_offset,
    hole_in_task_frame,
    insertion_decision,
    insertion_params,
    learning_state,
    reference_in_task_frame,
)
from vfal.spatial import Pose
from vfal.spatial.so3 import mat_to_quat

from .synthetic_cell import SyntheticCell, run_closed_loop

_EPS = float(np.finfo(np.float64).eps)


def _record_decisions(ctl: VFALController) -> list[dict[str, Any]]:
    """Wraps the controller's ``_force_insert`` (and the model update it makes) to record each
    call's inputs, the state it read and what it returned."""
    calls: list[dict[str, Any]] = []
    fast = ctl._force_insert
    update = ctl.model.update_unchecked
    pairs: list[tuple[np.ndarray, np.ndarray]] = []

    def spy_update(s: np.ndarray, y: np.ndarray) -> None:
        pairs.append((s.copy(), y.copy()))
        update(s, y)

    def spy(
        now_s: float,
        tool_p: list[float],
        tool_R: list[float],
        F_tool: list[float],
        fresh_force: bool,
        lost: bool,
    ) -> Any:
        pre = {
            "T_base_N": Pose(ctl._N_t.copy(), ctl._N_R.copy()),
            "anchor": ctl._anchor,
            "last": ctl._last,
            "v_pre": np.array(ctl._v_pre),
            "search_left": ctl._search_cycles < ctl._search_max_cycles,
        }
        pairs.clear()
        held, lam, u = fast(now_s, tool_p, tool_R, F_tool, fresh_force, lost)
        ct = ctl.contact_tracker
        pred = None
        if ctl._needs_prediction_in_contact and not lost:
            # Asked again at the same time, the smoothed reference returns the same pose.
            pred = ctl._contact_filter.predict_smoothed(now_s + ctl._execution_lead_s)
        calls.append(
            {
                **pre,
                "now_s": now_s,
                "T_base_tool": Pose(np.array(tool_p), np.array(tool_R).reshape(3, 3)),
                "wrench_tool": np.array(F_tool),
                "fresh_force": fresh_force,
                "pred": pred,
                "R_ref": np.array(ctl._contact_filter.reference_rotation).reshape(3, 3),
                "G": ctl.model.G.copy(),
                "pairs": list(pairs),
                "anchor_after": ctl._anchor,
                "held": held,
                "lambda_reg": lam,
                "u": np.array(u),
                "twist_fb": np.array(ctl._twist_fb),
                # The nut velocity the cycle used (the tracker updates before it is read).
                "nut_v": ct.velocity_mm_s if ct is not None and ct.engaged else None,
            }
        )
        return held, lam, u

    ctl._force_insert = spy  # type: ignore[method-assign]
    ctl.model.update_unchecked = spy_update  # type: ignore[method-assign]
    return calls


_METHODS = [
    "vfal",
    "admittance",
    "online_learning",
    "sync_vfal",
    "high_frequency_controller",
    "vfal_adaptive",
    "vfal_plus",
]


def _config(case: str) -> ControllerConfig:
    if case == "vfal_plus_searching":
        return method_config("vfal_plus")
    if case != "vfal_plus_relieving":
        return method_config(case)
    # The synthetic cell's lateral forces stay below the shipped 2 N deadband; 0.1 N lets the
    # relief act on most contact cycles.
    cfg = method_config("vfal_plus")
    relief = cfg.lateral_relief.model_copy(update={"deadband_n": 0.1})
    return cfg.model_copy(update={"lateral_relief": relief})


@pytest.mark.parametrize("case", [*_METHODS, "vfal_plus_relieving", "vfal_plus_searching"])
def test_readable_decision_equals_the_fast_path(case: str) -> None:
    cfg = _config(case)
    ctl = VFALController(cfg)
    calls = _record_decisions(ctl)
    # A moving hole seen with noise and latency and the tool offset laterally: the decisions
    # see lateral forces and a moving target. "searching": vision 4 mm off, beyond the
    # synthetic hole's 2.5 mm capture, so that the nut lands on the surface beside it.
    bias = np.array([4e-3, 0.0, 0.0]) if case == "vfal_plus_searching" else np.zeros(3)
    cell = SyntheticCell(
        hole_velocity_m_s=np.array([0.01, -0.006, 0.0]),
        vision_noise_m=0.3e-3,
        seed=5,
        vision_bias_m=bias,
    )
    run_closed_loop(ctl, cell)
    assert len(calls) > 20  # the run went through the contact stage (sync_vfal: 20 Hz)
    params = insertion_params(cfg)
    filter_velocity = cfg.method.terminal_velocity is TerminalVelocity.FILTER
    n_learned = n_relieved = n_searched = n_tracked = 0
    for c in calls:
        T_N, pred = c["T_base_N"], c["pred"]
        hole = (
            None if pred is None else HoleEstimate(np.array(pred[0]), c["R_ref"], np.array(pred[1]))
        )
        v_ref = np.array(pred[2]) if filter_velocity and pred is not None else c["v_pre"]
        d = insertion_decision(
            c["G"],
            T_N,
            c["T_base_tool"],
            c["wrench_tool"],
            hole,
            v_ref,
            c["lambda_reg"],
            params,
            c["search_left"],
            c["nut_v"],
        )
        n_tracked += c["nut_v"] is not None
        if params.surface_search is not None and hole is not None:
            n_searched += d.p[2] - hole_in_task_frame(T_N, hole)[2] < params.surface_search[1] and (
                -d.F[2] > params.surface_search[0]
            )
        position, quat = d.position_m, d.quat_base_tool
        last = c["last"]
        if params.command_blend > 0.0 and last is not None:
            q_last = last.quat if last.quat is not None else mat_to_quat(last.rotation)
            position, quat = blend_contact_command(
                position,
                quat,
                np.array(last.position_m),
                np.array(last.twist),
                q_last,
                params.command_blend,
                params.decision_period_s,
                T_N.rotation[:, 2],
            )
        held = c["held"]
        # Bit for bit: the z normalisation (a function of the reference only) and the
        # terminal twist, which reads u only through its normalised z.
        assert d.u[2] == c["u"][2]
        np.testing.assert_array_equal(d.twist_terminal, np.array(held.twist))
        # The eq. 2 solve is the one piece evaluated differently (solve_control's closed form
        # on G_u' G_u + mu I, the fast path a cached gain matrix or a reformulated
        # right-hand side), so u agrees to the solve's forward error: a backward-stable
        # Cholesky of a 6 x 6 system whose right-hand side sums 19 products,
        # |du| <= gamma cond(M) (|u*| + |M^-1| |rhs terms|); with gamma = 4 * 19 eps (the
        # accumulation length with headroom) that is below tol_u here.
        tol_u = _solve_tolerance(c["G"], d, c["lambda_reg"], params)
        np.testing.assert_allclose(d.u, c["u"], rtol=0.0, atol=tol_u)
        # Downstream of u everything is linear in it: the command moves by u in mm (1e-3 m per
        # mm; the blend only shrinks a difference) and deg (pi / 180 rad per deg, a quaternion
        # entry half that), the velocity term by the gain times the same factors; the 2 covers
        # R_N spreading a difference's largest entry over up to sqrt(3) components.
        np.testing.assert_allclose(position, held.position_m, rtol=0.0, atol=2 * tol_u * 1e-3)
        np.testing.assert_allclose(quat, held.quat, rtol=0.0, atol=2 * tol_u * DEG_TO_RAD)
        tol_fb = 2 * tol_u * params.velocity_gain_per_s * DEG_TO_RAD  # DEG_TO_RAD > 1e-3
        np.testing.assert_allclose(d.twist_feedback, c["twist_fb"], rtol=0.0, atol=tol_fb)
        if params.lateral_relief is not None:
            n_relieved += bool(np.hypot(d.F[0], d.F[1]) > params.lateral_relief[0])
        # The learning pair: the state the fresh wrench is paired with, bit for bit.
        if c["pairs"]:
            (s, y), anchor = c["pairs"][0], c["anchor"]
            p_a, F_a, t_a, v_a = (np.array(anchor[0]), np.array(anchor[1]), anchor[2], anchor[3])
            u_learn = executed_offset(d.p, p_a, np.array(v_a), c["now_s"] - t_a)
            np.testing.assert_array_equal(s, learning_state(p_a, F_a, u_learn))
            np.testing.assert_array_equal(y, d.F)
            n_learned += 1
        if c["fresh_force"]:
            p_n, F_n, _, v_n = c["anchor_after"]
            np.testing.assert_array_equal(p_n, d.p)
            np.testing.assert_array_equal(F_n, d.F)
            v_N, _ = reference_in_task_frame(T_N.rotation, v_ref, params.decision_period_s)
            np.testing.assert_array_equal(v_n, v_N)
    assert (n_learned > 0) == cfg.method.learn_online
    assert (n_relieved > 0) == (case == "vfal_plus_relieving")
    # The case meant to exercise the search did (the nut that lands beside the hole; the
    # synthetic cell's fins also push above the entry plane, so plain vfal_plus backs off too).
    if case == "vfal_plus_searching":
        assert n_searched > 0
    assert n_searched == 0 or cfg.method.surface_search
    # The synthetic cell's fins make peaks, so the tracker engages where it is on and the nut
    # goes in (in the searching case the detector restarts at each touch beside the hole).
    if case in ("vfal_plus", "vfal_plus_relieving"):
        assert n_tracked > 0
    assert n_tracked == 0 or cfg.method.contact_tracking


def _solve_tolerance(G: np.ndarray, d: Any, lambda_reg: float, params: Any) -> float:
    """The forward error bound of the eq. 2 solve described at its use [mm | deg]."""
    if params.axial_floor_n_per_mm is not None:
        G = G.copy()
        G[2, 14] = min(G[2, 14], -params.axial_floor_n_per_mm)
    Gu = G[:, 12:18]
    M = Gu.T @ Gu + (lambda_reg + params.solve_ridge) * np.eye(6)
    M_inv = np.linalg.inv(M)
    s = np.abs(np.concatenate((d.p, d.F, np.zeros(6), [1.0])))
    terms = np.abs(Gu.T) @ (np.abs(d.F_expected) + np.abs(G) @ s)
    terms += lambda_reg * (np.abs(d.p_target) + np.abs(d.p))
    u_star_mag = np.abs(M_inv) @ terms
    gamma = 4 * 19 * _EPS
    return float(gamma * np.linalg.cond(M) * np.max(u_star_mag))
