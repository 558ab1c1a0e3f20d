"""Runs the probes and a small bench on the newest MuJoCo pyproject.toml allows beside the
locked one, and prints where they differ: the day a MuJoCo release is adopted, its effect on
the world is seen.

    .venv/bin/python scripts/engine_check.py                    # newest allowed vs locked
    .venv/bin/python scripts/engine_check.py --mujoco 4.1.0     # a given release vs locked
    .venv/bin/python scripts/engine_check.py --trials 20 --json

It makes ``.venv-engine/`` (the lock's packages, then the other MuJoCo and what it needs),
runs ``vfal sim probe --json`` on every built-in scenario and ``vfal bench main --trials N``
in both environments (the locked one is ``.venv``, which scripts/test.sh or scripts/run.sh
make), and prints each probe field and each bench cell that differ. Exit status 0 when
everything agrees, 1 when something differs, 2 on a setup error.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
LOCKED = ROOT / ".venv"
OTHER = ROOT / ".venv-engine"
VOLATILE = {"realtime_factor"}  # wall-clock figures: they differ run to run
SCENARIOS = ("fixed", "1d", "1d_fast", "3d", "2d_human")


def _run(cmd: list[str], **kw: Any) -> str:
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=ROOT, **kw)
    return out.stdout


def mujoco_range() -> str:
    """The MuJoCo requirement of pyproject.toml, e.g. ``mujoco>=4.0.1,<5``."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    for d in deps:
        if d.replace(" ", "").startswith("mujoco"):
            return str(d).replace(" ", "")
    raise SystemExit("pyproject.toml names no mujoco requirement")


def make_other(version: str | None) -> None:
    py = OTHER / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(OTHER)], check=True)
    pip = [str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
    subprocess.run(
        [*pip, "--require-hashes", "--no-deps", "-r", str(ROOT / "requirements/lock.txt")],
        check=True,
    )
    want = f"mujoco=={version}" if version else mujoco_range()
    subprocess.run([*pip, "--upgrade", want], check=True)
    subprocess.run([*pip, "--no-deps", "--no-build-isolation", "-e", str(ROOT)], check=True)


def mujoco_version(venv: Path) -> str:
    return _run(
        [str(venv / "bin/python"), "-c", "import mujoco; print(mujoco.__version__)"]
    ).strip()


def probes(venv: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for s in SCENARIOS:
        line = _run([str(venv / "bin/vfal"), "sim", "probe", "--scenario", s, "--json"])
        out[s] = {k: v for k, v in json.loads(line).items() if k not in VOLATILE}
    return out


def bench(venv: Path, trials: int, workers: int, out: Path) -> dict[str, dict[str, Any]]:
    """Per trial (method/scenario/seed): success, failure reason and wrench MSE."""
    shutil.rmtree(out, ignore_errors=True)  # a fresh run: never resume into an old one
    subprocess.run(
        [str(venv / "bin/vfal"), "bench", "main", "--trials", str(trials), "--workers",
         str(workers), "--out", str(out), "--no-progress", "--no-plots"],
        check=True, cwd=ROOT, capture_output=True,
    )  # fmt: skip
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines() if x]
    return {
        f"{r['method']}/{r['scenario']}/{r['seed']}": {
            "success": r["success"],
            "failure_reason": r["failure_reason"],
            "wrench_mse": r["wrench_mse"],
        }
        for r in rows
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mujoco", help="the MuJoCo release to compare (default: newest allowed)")
    ap.add_argument("--trials", type=int, default=10, help="seeds per cell of the bench")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if not (LOCKED / "bin/vfal").exists():
        print("no .venv: run ./scripts/test.sh first", file=sys.stderr)
        return 2
    make_other(args.mujoco)
    versions = {"locked": mujoco_version(LOCKED), "other": mujoco_version(OTHER)}
    runs = ROOT / "runs" / "engine_check"
    report: dict[str, Any] = {"mujoco": versions, "probe_differences": [], "bench": {}}
    p_locked, p_other = probes(LOCKED), probes(OTHER)
    for s in SCENARIOS:
        for k in sorted(set(p_locked[s]) | set(p_other[s])):
            a, b = p_locked[s].get(k), p_other[s].get(k)
            if a != b:
                report["probe_differences"].append(
                    {"scenario": s, "field": k, "locked": a, "other": b}
                )
    b_locked = bench(LOCKED, args.trials, args.workers, runs / f"mujoco-{versions['locked']}")
    b_other = bench(OTHER, args.trials, args.workers, runs / f"mujoco-{versions['other']}")
    cells: dict[str, dict[str, int]] = {}
    differing = []
    for key in sorted(set(b_locked) | set(b_other)):
        cell = key.rsplit("/", 1)[0]
        c = cells.setdefault(cell, {"locked": 0, "other": 0, "trials": 0})
        c["trials"] += 1
        c["locked"] += bool(b_locked.get(key, {}).get("success"))
        c["other"] += bool(b_other.get(key, {}).get("success"))
        if b_locked.get(key) != b_other.get(key):
            differing.append(key)
    report["bench"] = {"cells": cells, "differing_trials": differing}
    same = not report["probe_differences"] and not differing
    report["agree"] = same
    if args.json:
        print(json.dumps(report))
        return 0 if same else 1
    print(f"MuJoCo {versions['locked']} (locked) against {versions['other']}")
    if report["probe_differences"]:
        print("probes that differ:")
        for d in report["probe_differences"]:
            print(f"  {d['scenario']:<9} {d['field']:<28} {d['locked']!r} -> {d['other']!r}")
    else:
        print("probes: identical on every built-in scenario")
    print(f"bench main, {args.trials} seeds per cell: successes locked / other")
    for cell, c in cells.items():
        mark = "" if c["locked"] == c["other"] else "   <- differs"
        print(f"  {cell:<32} {c['locked']:>3} / {c['other']:<3} of {c['trials']}{mark}")
    print(f"trials whose outcome, failure reason or wrench MSE differ: {len(differing)}")
    for key in differing[:20]:
        print(f"  {key}: {b_locked.get(key)} -> {b_other.get(key)}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
