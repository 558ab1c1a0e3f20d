"""Speed of the simulated cell: real-time factor, overhead over MuJoCo, rendering.

    python benchmarks/sim_speed.py --json

Prints one JSON object:
* ``realtime_factor``: simulated seconds per wall second of a trial without rendering (a
  straight insertion into the 1D base: 30 mm approach at 10 mm/s, then the fins), one core;
* ``overhead_ratio``: that trial's wall time over the wall time spent inside ``mj_step`` during
  the same trial (same model, same run): what the Python around the physics costs;
* ``bare_step_us``: mean ``mj_step`` time in that trial [us];
* ``render_ms_320x240``, ``render_ms_640x480``: median time of one RGB-D frame (colour and
  depth renders) [ms].

Machines here are shared and noisy: the ratio is measured within one run, and each figure is
the best of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
# One core, as the figure is defined: no BLAS threads spinning beside the simulation.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from vfal.scenario import load_scenario
from vfal.sim.camera import SimCamera
from vfal.sim.cell import SimCell
from vfal.sim.probe import ProbeSettings, _still, straight_push


def trial(cell: SimCell, seed: int) -> tuple[float, float, float, int]:
    st = ProbeSettings(insert_speed_mm_s=10.0)
    t0 = time.perf_counter()
    r = straight_push(cell, np.zeros(2), st, seed)
    wall = time.perf_counter() - t0
    steps = round(r.sim_s / cell.dt_s)
    return r.sim_s, wall, cell.physics_wall_s, steps


def render_ms(cell: SimCell, w: int, h: int, n: int = 15) -> float:
    cam = SimCamera(cell, w, h)
    cam.capture()  # first frame compiles shaders and uploads the model
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        cam.capture()
        times.append(time.perf_counter() - t0)
    cam.close()
    return float(np.median(times) * 1e3)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument(
        "--limit-stage",
        choices=("saturate", "replan"),
        help="the arm controller's limit stage (default: the scenario's, saturate)",
    )
    args = ap.parse_args()
    scn = load_scenario("1d")
    if args.limit_stage:
        ctl = scn.controller.model_copy(update={"limit_stage": args.limit_stage})
        scn = scn.model_copy(update={"controller": ctl})
    cell = SimCell(_still(scn), seed=0)
    best = None
    for k in range(args.repeats):
        sim_s, wall, phys, steps = trial(cell, seed=k)
        rtf, ratio = sim_s / wall, wall / phys
        if best is None or rtf > best[0]:
            best = (rtf, ratio, phys / steps * 1e6)
    assert best is not None
    out = {"realtime_factor": best[0], "overhead_ratio": best[1], "bare_step_us": best[2]}
    if not args.no_render:
        out["render_ms_320x240"] = render_ms(cell, 320, 240)
        out["render_ms_640x480"] = render_ms(cell, 640, 480)
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:<20} {v:.3f}")


if __name__ == "__main__":
    main()
