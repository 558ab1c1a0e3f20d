"""Compute per control cycle of the full VFAL step, against a naive reference in the same run.

The inputs come from a closed loop of :class:`vfal.control.VFALController` (method ``vfal``)
against a small deterministic load generator (a perfect robot, a hole moving at 10 mm/s seen at
20 Hz with 75 ms latency, a sawtooth fin force that never completes). Both sides are then fresh
controllers fed exactly those inputs, in alternating blocks of 250 cycles (each side warm, both
under the same machine load), and every ``step`` of the contact stage is timed (INSERT cycles
with a solve; one in six folds a vision estimate).

* **VFAL** (``p50_us``, ``p99_us``): the controller as shipped: per cycle the LML update of
  :class:`vfal.control.LinearForceModel` (O(19^2), one stacked product and one rank-one
  update), the target filter's prediction, the closed-form solve of eq. 2
  (:class:`vfal.control.vision_regularised.ControlSolver`, 6 x 6 Cholesky), z normalisation
  and clamps, command shaping, the fin-peak detector and the stage machine.
* **naive** (``naive_p50_us``, ``naive_p99_us``): the same controller, same target
  prediction, stage logic, pose handling and shaping, with the two pieces under test replaced
  by their textbook forms: :class:`KroneckerKF`, a plain Kalman filter over the 114 states of
  vec(G) (dense ``H = kron(s', I6)``, dense 114 x 114 ``P``, ``S``, ``K``, Joseph covariance
  update), and :class:`LstsqSolve`, ``np.linalg.lstsq`` on the stacked least-squares problem
  ``[G_u; sqrt(lambda + ridge) I] u = [F_exp - c; lambda / sqrt(lambda + ridge) (p_t - p)]``.
  Its commands are checked against the fast side's (``max_command_diff_m``): both solve the
  same problem, so they agree to roundoff.

The two pieces alone (``lml_solve_p50_us``, ``naive_lml_solve_p50_us``,
``lml_solve_speedup``): the model updates and solves one fast controller made in that stream,
replayed on fresh models (the fast model and ``ControlSolver``; ``KroneckerKF`` and
``LstsqSolve``), each pair of one update and the solve that follows it timed, in the same
alternating blocks. The full step's ratio is bounded by the code both sides share: with the
fast pieces free it would be about ``naive_p50_us / (p50_us - lml_solve_p50_us)``
(``speedup_bound``; medians do not subtract exactly, and the naive side's shared code runs
slower than the fast side's, its caches cleared by the 114 x 114 products, so the bound is an
estimate).

Timing: ``p50_us``, ``p99_us``, ``naive_*`` and ``speedup_vs_naive`` (= naive p50 / VFAL p50)
are the **compute** per cycle, the thread's CPU time (``time.thread_time_ns``, ns resolution,
~0.3 us per read on both sides); the ``wall_*`` figures are ``perf_counter_ns`` and include
the time the process was preempted, which on a shared machine sets the wall p99 (a 4 ms time
slice). On a quiet machine the two agree. The load average is printed with the figures: a busy
sibling hyperthread slows the interpreted step more than the naive reference's BLAS products.

Example::

    .venv/bin/python benchmarks/control_step.py --json
    .venv/bin/python benchmarks/control_step.py --cycles 20000
"""

from __future__ import annotations

import os

# One BLAS thread: a 125 Hz loop must not share a thread pool with the rest of the process, and
# the naive reference's 114 x 114 products otherwise spend their p99 waiting for busy cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import itertools
import json
import math
import platform
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from vfal.control import Stage, TargetObservation, VFALController, method_config
from vfal.control.lml import CONTROL, LinearForceModel
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench
from vfal.spatial.so3 import exp_so3

DT = 0.008
R_DOWN = exp_so3(np.array([math.pi, 0.0, 0.0]))
N_W, N_S = 6, 19


class KroneckerKF:
    """The naive model: a textbook Kalman filter over x = vec(G) (column-major, 114 states).

    y = G s = (s' kron I6) vec(G); random-walk dynamics with Cov = Q kron I6; measurement noise
    R = I6 (LML's normalisation). Same interface as the controller's model (``G``,
    ``version``, ``reset``, ``update_unchecked``).
    """

    def __init__(self, model: LinearForceModel) -> None:
        self._G0, self._Sigma0 = model.G.copy(), model.Sigma.copy()
        self.Qf = np.kron(model.Q, np.eye(N_W))
        self.I = np.eye(N_W * N_S)
        self.version = 0
        self.reset()

    @property
    def G(self) -> np.ndarray:
        return self.x.reshape(N_W, N_S, order="F")

    def reset(self) -> None:
        self.x = self._G0.reshape(-1, order="F").copy()
        self.P = np.kron(self._Sigma0, np.eye(N_W))
        self.version += 1

    def update_unchecked(self, s: np.ndarray, y: np.ndarray) -> None:
        P = self.P + self.Qf
        H = np.kron(s[None, :], np.eye(N_W))
        S = H @ P @ H.T + np.eye(N_W)
        K = np.linalg.solve(S, H @ P).T
        self.x = self.x + K @ (y - H @ self.x)
        A = self.I - K @ H
        self.P = A @ P @ A.T + K @ K.T
        self.version += 1


class LstsqSolve:
    """The naive solve of eq. 2: ``np.linalg.lstsq`` on the stacked problem (module docstring),
    whose normal equations are the closed form's, ridge included."""

    def __init__(self, model: KroneckerKF) -> None:
        self.model = model

    def solve(
        self,
        p_prev: Sequence[float],
        F_prev: Sequence[float],
        F_expected_z: float,
        p_target: Sequence[float],
        lambda_reg: float,
        ridge: float = 0.0,
    ) -> list[float]:
        G = self.model.G
        p, F, p_t = np.array(p_prev), np.array(F_prev), np.array(p_target)
        F_exp = np.zeros(N_W)
        F_exp[2] = F_expected_z
        c = G[:, :6] @ p + G[:, 6:12] @ F + G[:, 18]
        w = math.sqrt(lambda_reg + ridge)
        A = np.vstack([G[:, CONTROL], w * np.eye(N_W)])
        b = np.concatenate([F_exp - c, (lambda_reg / w) * (p_t - p)])
        u: list[float] = np.linalg.lstsq(A, b, rcond=None)[0].tolist()
        return u


def _wrench(t: float, tool: Pose, hole: Pose) -> Wrench:
    d = hole.rotation.T @ (tool.position_m - hole.position_m)
    F = np.zeros(6)
    if d[2] > 0.0:
        F[:2] = -2000.0 * d[:2]
        F[2] = -(2.0 + 10.0 * ((d[2] / 1.5e-3) % 1.0))
    F[:3] = tool.rotation.T @ hole.rotation @ F[:3]
    return Wrench(t, F)


_BLOCK = 250
"""Cycles per timing block: each controller runs this many cycles in a row (warm caches; the
naive reference's 114 x 114 products evict the fast step's), blocks alternate so that both
sides sample the same machine load."""

_Inputs = tuple[float, ToolState, Wrench, list[TargetObservation]]


def _closed_loop_inputs(cycles: int) -> list[_Inputs]:
    """The inputs of a closed loop run of VFAL until ``cycles`` contact-stage decisions."""
    ctl = VFALController(method_config("vfal"))
    v_hole = np.array([0.01, 0.004, 0.0])
    p_hole0 = np.array([0.5, 0.0, 0.1])
    tool = Pose(p_hole0 + np.array([0.0, 0.0, 0.03]), R_DOWN)
    pending: list[TargetObservation] = []
    next_capture, t = 0.0, 0.0
    inputs: list[_Inputs] = []
    decisions = 0
    while decisions < cycles:
        hole = Pose(p_hole0 + v_hole * t, R_DOWN)
        while next_capture <= t:
            h = Pose(p_hole0 + v_hole * next_capture, R_DOWN)
            pending.append(TargetObservation(next_capture, next_capture + 0.075, h))
            next_capture += 0.05
        ready = [o for o in pending if o.available_time_s <= t]
        pending = [o for o in pending if o.available_time_s > t]
        inputs.append((t, ToolState(t, tool, np.zeros(6)), _wrench(t, tool, hole), ready))
        cmd = ctl.step(*inputs[-1])
        if cmd.stage is Stage.INSERT and cmd.info.u is not None:
            decisions += 1
        elif cmd.stage not in (Stage.WAIT_TARGET, Stage.APPROACH, Stage.DESCEND, Stage.CONTACT):
            raise RuntimeError(f"load generator left the contact stage: {cmd.stage}")
        tool = cmd.T_base_tool_target
        t += DT
    return inputs


_Call = tuple[str, tuple[Any, ...]]


def _model_and_solve_calls(inputs: list[_Inputs]) -> list[tuple[_Call, _Call]]:
    """Every (model update, solve) pair of a fast controller's run over ``inputs``, in order,
    with copies of their arguments (a cycle with a fresh wrench updates, then solves)."""
    ctl = VFALController(method_config("vfal"))
    calls: list[_Call] = []
    update, solve = ctl.model.update_unchecked, ctl.solver.solve

    def record_update(s: np.ndarray, y: np.ndarray) -> None:
        calls.append(("u", (s.copy(), y.copy())))
        update(s, y)

    def record_solve(*args: Any) -> list[float]:
        calls.append(("s", tuple(list(a) if isinstance(a, list) else a for a in args)))
        return solve(*args)

    ctl.model.update_unchecked = record_update  # type: ignore[method-assign,assignment]
    ctl.solver.solve = record_solve  # type: ignore[method-assign,assignment]
    for now_s, state, wrench, ready in inputs:
        ctl.step(now_s, state, wrench, ready)
    return [(a, b) for a, b in itertools.pairwise(calls) if (a[0], b[0]) == ("u", "s")]


def _time_pieces(pairs: list[tuple[_Call, _Call]]) -> dict[str, list[int]]:
    """Thread CPU time [ns] of each (update, solve) pair on fresh models of both kinds."""
    fast = VFALController(method_config("vfal"))
    naive_model = KroneckerKF(VFALController(method_config("vfal")).model)
    sides = {
        "fast": (fast.model.update_unchecked, fast.solver.solve),
        "naive": (naive_model.update_unchecked, LstsqSolve(naive_model).solve),
    }
    cpu = time.thread_time_ns
    out: dict[str, list[int]] = {"fast": [], "naive": []}
    for start in range(0, len(pairs), _BLOCK):
        block = pairs[start : start + _BLOCK]
        for name, (update, solve) in sides.items():
            for (_, u_args), (_, s_args) in block:
                c0 = cpu()
                update(*u_args)
                solve(*s_args)
                out[name].append(cpu() - c0)
    return out


def run(cycles: int) -> dict[str, float | int | str]:
    inputs = _closed_loop_inputs(cycles)
    fast = VFALController(method_config("vfal"))
    naive = VFALController(method_config("vfal"))
    naive.model = KroneckerKF(naive.model)  # type: ignore[assignment]
    naive.solver = LstsqSolve(naive.model)  # type: ignore[arg-type,assignment]
    cpu_ns: dict[str, list[int]] = {"fast": [], "naive": []}
    wall_ns: dict[str, list[int]] = {"fast": [], "naive": []}
    commands: dict[str, list[np.ndarray]] = {"fast": [], "naive": []}
    wall, cpu = time.perf_counter_ns, time.thread_time_ns
    for start in range(0, len(inputs), _BLOCK):
        block = inputs[start : start + _BLOCK]
        for name, ctl in (("fast", fast), ("naive", naive)):
            for now_s, state, wrench, ready in block:
                w0, c0 = wall(), cpu()
                cmd = ctl.step(now_s, state, wrench, ready)
                c1, w1 = cpu(), wall()
                if cmd.stage is Stage.INSERT and cmd.info.u is not None:
                    cpu_ns[name].append(c1 - c0)
                    wall_ns[name].append(w1 - w0)
                commands[name].append(cmd.T_base_tool_target.position_m)
    if len(cpu_ns["fast"]) != len(cpu_ns["naive"]):
        raise RuntimeError("naive reference diverged from the fast controller's stages")
    diff_m = float(np.abs(np.array(commands["fast"]) - np.array(commands["naive"])).max())

    def pct(samples_ns: list[int], q: float) -> float:
        return round(float(np.percentile(np.array(samples_ns) / 1e3, q)), 2)

    pieces = _time_pieces(_model_and_solve_calls(inputs))
    p50, n50 = pct(cpu_ns["fast"], 50), pct(cpu_ns["naive"], 50)
    k50, nk50 = pct(pieces["fast"], 50), pct(pieces["naive"], 50)
    w50, nw50 = pct(wall_ns["fast"], 50), pct(wall_ns["naive"], 50)
    return {
        "p50_us": p50,
        "p99_us": pct(cpu_ns["fast"], 99),
        "speedup_vs_naive": round(n50 / p50, 2),
        "naive_p50_us": n50,
        "naive_p99_us": pct(cpu_ns["naive"], 99),
        "wall_p50_us": w50,
        "wall_p99_us": pct(wall_ns["fast"], 99),
        "wall_speedup_vs_naive": round(nw50 / w50, 2),
        "naive_wall_p50_us": nw50,
        "lml_solve_p50_us": k50,
        "naive_lml_solve_p50_us": nk50,
        "lml_solve_speedup": round(nk50 / k50, 2),
        "speedup_bound": round(n50 / (p50 - k50), 2),
        "max_command_diff_m": float(f"{diff_m:.3g}"),
        "cycles": len(cpu_ns["fast"]),
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000, help="timed contact-stage cycles")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    result = run(args.cycles)
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:>18}: {value}")


if __name__ == "__main__":
    main()
