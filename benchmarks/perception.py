"""Accuracy and speed of the CAD pose estimator on rendered frames of a moving base.

Prints one JSON object: per resolution, translation/rotation error statistics, the median
tracking step (wall clock, as the estimator reports it, and the thread's CPU time, which other
processes on a shared machine do not inflate), frames to flag a full occlusion, and false
losses over unoccluded frames; the top-level figures are the worse of the resolutions. Also
the fitted fast-estimator parameters (position_noise_mm: per-axis std of the error about its
mean; position_bias_mm: that mean, per camera axis; the error's lag-1 autocorrelation and the
first-order correlation time it implies; rotation_noise_deg; latency_s: median step).

The 1D base (default) drives on at 40 mm/s towards the camera and starts to leave the bottom
of the image after ~7 s (150 frames at 20 Hz), so its runs are 100 frames; the long
false-loss check uses the hand-pushed 2D base, which wanders within 80 mm of its start:

    MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/perception.py --json --frames 100
    MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/perception.py --json --frames 1000 \
        --scenario 2d_human --resolutions 320x240
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from vfal.perception.cad_estimator import CadPoseEstimator
from vfal.perception.calibration import pose_errors
from vfal.perception.vision_errors import fit_error_process
from vfal.runtime.sim_perception import sim_base_cad_model
from vfal.scenario import load_scenario
from vfal.scenario.schema import OcclusionEvent
from vfal.sim.camera import SimCamera
from vfal.sim.cell import SimCell
from vfal.spatial import Pose

FRAME_S = 0.05  # 20 Hz


def _truth(cell: SimCell, cam: SimCamera) -> Pose:
    d = cell.data
    T_wo = Pose(d.xpos[cell.b_base].copy(), d.xmat[cell.b_base].reshape(3, 3).copy())
    return cam.T_world_camera().inverse() @ T_wo


def run(scenario: str, width: int, height: int, frames: int) -> dict[str, Any]:
    cell = SimCell(load_scenario(scenario), seed=0)
    cam = SimCamera(cell, width, height)
    est = CadPoseEstimator(sim_base_cad_model(cell.model))
    errs, steps, cpu_steps, axis_err, false_losses = [], [], [], [], 0
    reasons: Counter[str] = Counter()
    for k in range(frames + 1):
        cell.sleep_until(cell.now_s() + FRAME_S)
        f = cam.capture()
        t_cpu = time.thread_time()
        r = est.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        t_cpu = time.thread_time() - t_cpu
        if k == 0:
            continue  # the first frame initialises
        false_losses += r.lost
        if r.lost:
            reasons[r.reason.split(":")[0]] += 1
        T_true = _truth(cell, cam)
        errs.append(pose_errors(r.T_camera_object, T_true))
        axis_err.append((r.T_camera_object.position_m - T_true.position_m) * 1e3)
        steps.append(r.compute_s * 1e3)
        cpu_steps.append(t_cpu * 1e3)
    e = np.array(errs)
    fit = fit_error_process(np.array(axis_err), FRAME_S)  # camera frame [mm]
    # Occlusion: the occluder covers the base from 1 s for 0.5 s; count the occluded frames
    # before the first lost flag (0: flagged on the first occluded frame; all of the event's
    # frames, 10 or more, when never flagged).
    scn = load_scenario(scenario).model_copy(
        update={"occlusions": (OcclusionEvent(start_s=1.0, duration_s=0.5),)}
    )
    cell = SimCell(scn, seed=0)
    cam = SimCamera(cell, width, height)
    est = CadPoseEstimator(sim_base_cad_model(cell.model))
    detect = 0
    for _ in range(40):
        cell.sleep_until(cell.now_s() + FRAME_S)
        f = cam.capture()
        r = est.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        if cell.occluded(f.capture_time_s):
            if r.lost:
                break
            detect += 1
    return {
        "translation_error_median_mm": float(np.median(e[:, 0])),
        "translation_error_p95_mm": float(np.percentile(e[:, 0], 95)),
        "rotation_error_median_deg": float(np.median(e[:, 1])),
        "track_ms_median": float(np.median(steps)),
        "track_ms_p95": float(np.percentile(steps, 95)),
        "track_cpu_ms_median": float(np.median(cpu_steps)),
        "loss_detect_frames": float(detect),
        "false_losses": float(false_losses),
        "frames": float(frames),
        "false_loss_reasons": dict(reasons),
        "fit_position_noise_mm": float(np.mean(fit.std)),
        # The error's mean and its frame-to-frame correlation (vfal.perception.vision_errors):
        # what the real-cell model's estimator_offset_mm and correlated noise take.
        "fit_position_bias_mm": [float(x) for x in fit.mean],
        "fit_position_lag1_autocorrelation": [float(x) for x in fit.lag1_autocorrelation],
        "fit_noise_correlation_time_s": fit.correlation_time_s,
        "fit_rotation_noise_deg": float(np.median(e[:, 1]) / np.sqrt(2.0)),
        "fit_latency_s": float(np.median(steps) * 1e-3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="Print one JSON object.")
    ap.add_argument(
        "--frames", type=int, default=100, help="Unoccluded frames (1D base: at most ~140)."
    )
    ap.add_argument("--resolutions", default="320x240,640x480")
    ap.add_argument("--scenario", default="1d", help="Built-in scenario with a moving base.")
    a = ap.parse_args()
    out: dict[str, object] = {}
    rows = {}
    for res in a.resolutions.split(","):
        w, h = (int(x) for x in res.split("x"))
        rows[res] = run(a.scenario, w, h, a.frames)
    worst = (
        "translation_error_median_mm",
        "translation_error_p95_mm",
        "rotation_error_median_deg",
        "track_ms_median",
        "loss_detect_frames",
        "false_losses",
    )
    for k in worst:
        out[k] = max(float(r[k]) for r in rows.values())
    out["scenario"] = a.scenario
    out["by_resolution"] = rows
    # Timings are wall clock on a shared machine: the load says how much others ran.
    out["load_average_1_5_15min"] = list(os.getloadavg())
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
