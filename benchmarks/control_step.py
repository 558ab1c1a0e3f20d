"""Compute per control cycle of the full VFAL step, against a naive reference.

Runs :class:`vfal.control.VFALController` (method ``vfal``) closed loop against a small
deterministic load generator (a perfect robot, a hole moving at 10 mm/s seen at 20 Hz with
75 ms latency, a sawtooth fin force that never completes), and times every ``step`` call made in
the contact stage: LML update, target prediction, solve, shaping and stage logic. The naive
reference is timed in the same run on the same (state, wrench) stream: the 114-state Kalman
filter over vec(G) with its Kronecker-form measurement matrix and ``np.linalg.lstsq`` on the
stacked least-squares problem each cycle. The naive figure covers only the model update and the
solve (not the filter, stage logic or pose handling), so ``speedup_vs_naive`` = naive p50 / full
step p50 understates the gain.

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
import json
import math
import platform
import time

import numpy as np

from vfal.control import Stage, TargetObservation, VFALController, method_config
from vfal.control.so3 import exp_so3
from vfal.interfaces import ToolState
from vfal.spatial import Pose, Wrench

DT = 0.008
R_DOWN = exp_so3(np.array([math.pi, 0.0, 0.0]))


class KroneckerKF:
    """The naive reference: a textbook Kalman filter over x = vec(G) (114 states)."""

    def __init__(self, G0: np.ndarray, Sigma0: np.ndarray, Q: np.ndarray) -> None:
        self.x = G0.reshape(-1, order="F").copy()
        self.P = np.kron(Sigma0, np.eye(6))
        self.Qf = np.kron(Q, np.eye(6))
        self.I = np.eye(114)

    def update(self, w: np.ndarray, y: np.ndarray) -> None:
        P = self.P + self.Qf
        H = np.kron(w[None, :], np.eye(6))
        S = H @ P @ H.T + np.eye(6)
        K = np.linalg.solve(S, H @ P).T
        self.x = self.x + K @ (y - H @ self.x)
        A = self.I - K @ H
        self.P = A @ P @ A.T + K @ K.T


def naive_solve(G: np.ndarray, p: np.ndarray, F: np.ndarray, lam: float) -> np.ndarray:
    F_exp = np.zeros(6)
    F_exp[2] = max(F[2] - 1.0, -30.0)
    c = G[:, :6] @ p + G[:, 6:12] @ F + G[:, 18]
    A = np.vstack([G[:, 12:18], math.sqrt(lam) * np.eye(6)])
    b = np.concatenate([F_exp - c, math.sqrt(lam) * (p - p)])
    u: np.ndarray = np.linalg.lstsq(A, b, rcond=None)[0]
    return u


def _wrench(t: float, tool: Pose, hole: Pose) -> Wrench:
    d = hole.rotation.T @ (tool.position_m - hole.position_m)
    F = np.zeros(6)
    if d[2] > 0.0:
        F[:2] = -2000.0 * d[:2]
        F[2] = -(2.0 + 10.0 * ((d[2] / 1.5e-3) % 1.0))
    F[:3] = tool.rotation.T @ hole.rotation @ F[:3]
    return Wrench(t, F)


def run(cycles: int) -> dict[str, float | int | str]:
    ctl = VFALController(method_config("vfal"))
    v_hole = np.array([0.01, 0.004, 0.0])
    p_hole0 = np.array([0.5, 0.0, 0.1])
    tool = Pose(p_hole0 + np.array([0.0, 0.0, 0.03]), R_DOWN)
    pending: list[TargetObservation] = []
    next_capture, t = 0.0, 0.0
    times_ns: list[int] = []
    stream: list[tuple[np.ndarray, np.ndarray]] = []
    k = 0
    while len(times_ns) < cycles:
        hole = Pose(p_hole0 + v_hole * t, R_DOWN)
        while next_capture <= t:
            h = Pose(p_hole0 + v_hole * next_capture, R_DOWN)
            pending.append(TargetObservation(next_capture, next_capture + 0.075, h))
            next_capture += 0.05
        ready = [o for o in pending if o.available_time_s <= t]
        pending = [o for o in pending if o.available_time_s > t]
        state = ToolState(t, tool, np.zeros(6))
        wrench = _wrench(t, tool, hole)
        t0 = time.perf_counter_ns()
        cmd = ctl.step(t, state, wrench, ready)
        t1 = time.perf_counter_ns()
        if cmd.stage is Stage.INSERT and cmd.info.u is not None:
            times_ns.append(t1 - t0)
            stream.append((cmd.info.u, wrench.wrench_tool))
        if cmd.stage not in (Stage.WAIT_TARGET, Stage.APPROACH, Stage.DESCEND) and (
            cmd.stage not in (Stage.CONTACT, Stage.INSERT)
        ):
            raise RuntimeError(f"load generator left the contact stage: {cmd.stage}")
        tool = cmd.T_base_tool_target
        t += DT
        k += 1

    lml = ctl.model
    naive = KroneckerKF(lml.G, lml.Sigma, lml.Q)
    rng = np.random.default_rng(0)
    naive_ns: list[int] = []
    for u, F in stream:
        s = np.concatenate([rng.normal(size=6), F, u, [1.0]])
        t0 = time.perf_counter_ns()
        naive.update(s, F)
        G = naive.x.reshape(6, 19, order="F")
        naive_solve(G, s[:6], F, 0.1)
        naive_ns.append(time.perf_counter_ns() - t0)

    us = np.array(times_ns) / 1e3
    nus = np.array(naive_ns) / 1e3
    p50, p99 = float(np.percentile(us, 50)), float(np.percentile(us, 99))
    n50, n99 = float(np.percentile(nus, 50)), float(np.percentile(nus, 99))
    return {
        "p50_us": round(p50, 2),
        "p99_us": round(p99, 2),
        "speedup_vs_naive": round(n50 / p50, 2),
        "naive_p50_us": round(n50, 2),
        "naive_p99_us": round(n99, 2),
        "cycles": len(us),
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
