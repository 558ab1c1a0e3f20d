"""Throughput of ``vfal bench main``: trials per minute, and scaling from 1 to 2 workers.

    python benchmarks/bench_throughput.py --json [--trials 4] [--cad-trials 1]

Runs the ``main`` table (10 cells: five methods on the 1D and 3D bases) with ``--trials``
seeds per cell, once with one worker and once with two, into fresh temporary folders, and
prints one JSON object:

* ``trials_per_min_fast_1``, ``trials_per_min_fast_2``: finished trials per wall minute with
  the fast estimator (ground truth plus fitted noise, latency and dropouts), 1 and 2 workers;
* ``scaling_efficiency``: ``rate_2 / (2 * rate_1)`` (1.0 is perfect scaling);
* ``trials_per_min_cad_2``: with the rendered CAD estimator on 2 workers, over
  ``--cad-trials`` seeds of the ``vfal`` cells only (a CAD trial renders and registers every
  20 Hz frame: minutes each on these CPUs); omitted with ``--cad-trials 0``;
* ``n_fast``, ``n_cad``: trials behind each figure.

Both worker counts run the same trials in the same run, so the ratio is measured under the
same machine load (these machines are shared and noisy); absolute rates move with the load.
The results are identical whichever worker count ran them (tests/experiments/test_backends.py);
only the wall time differs.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from vfal.experiments.runner import resolve_tables, run_sweep
from vfal.experiments.tables import TableDef


def rate(
    tables: list[TableDef], trials: int, workers: int, estimator: str | None
) -> tuple[float, int]:
    """Trials per minute of one sweep into a fresh folder."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        s = run_sweep(tables, trials, Path(d), workers=workers, estimator=estimator)
        wall = time.perf_counter() - t0
    return s.ran / wall * 60.0, s.ran


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--trials", type=int, default=4, help="seeds per cell, fast estimator")
    ap.add_argument("--cad-trials", type=int, default=1, help="seeds per vfal cell, CAD")
    args = ap.parse_args()
    tables = resolve_tables(["main"])
    r1, n1 = rate(tables, args.trials, 1, None)
    r2, _ = rate(tables, args.trials, 2, None)
    out: dict[str, float | int] = {
        "trials_per_min_fast_1": r1,
        "trials_per_min_fast_2": r2,
        "scaling_efficiency": r2 / (2.0 * r1),
        "n_fast": n1,
    }
    if args.cad_trials > 0:
        cad_tables = resolve_tables(["main"], methods=["vfal"])
        rc, nc = rate(cad_tables, args.cad_trials, 2, "cad")
        out["trials_per_min_cad_2"] = rc
        out["n_cad"] = nc
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:<24} {v:.3f}" if isinstance(v, float) else f"{k:<24} {v}")


if __name__ == "__main__":
    main()
