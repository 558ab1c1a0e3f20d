"""The environment a result was measured in, recorded beside it.

Every results line of ``vfal bench`` and every ``vfal run --json`` line carries an
``environment`` object: the vfal version, the git commit of the source and whether its tree had
changes, Python, MuJoCo, NumPy and SciPy, the platform, and the SHA-256 of the resolved
scenario (its every field, as JSON). Trials are paired only if they ran in one world: a sweep
that resumes into a folder written under another environment is refused unless the caller
allows mixing (:func:`mixed_environment`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from vfal.scenario import Scenario

PAIRING_KEYS = ("vfal", "git_commit", "git_dirty", "python", "mujoco", "numpy", "scipy", "platform")
"""The fields two trials must share to be paired (the scenario's hash is compared per scenario)."""


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


@functools.cache
def software() -> dict[str, Any]:
    """The scenario-independent part (computed once per process)."""
    src = Path(__file__).resolve().parent
    commit = _git(["rev-parse", "HEAD"], src)
    dirty = None
    if commit is not None:
        status = _git(["status", "--porcelain", "--untracked-files=no"], src)
        dirty = None if status is None else bool(status)
    return {
        "vfal": _version("vfal"),
        "git_commit": commit,
        "git_dirty": dirty,
        "python": platform.python_version(),
        "mujoco": _version("mujoco"),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "platform": f"{platform.system()}-{platform.machine()}",
        "python_implementation": sys.implementation.name,
    }


def scenario_hash(scn: Scenario) -> str:
    """SHA-256 of the resolved scenario: every field, defaults included, as sorted JSON."""
    text = json.dumps(scn.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def environment(scn: Scenario | None = None) -> dict[str, Any]:
    """The environment object of a results line (``scenario_sha256`` only with a scenario)."""
    env = dict(software())
    if scn is not None:
        env["scenario_sha256"] = scenario_hash(scn)
    return env


def mixed_environment(rows: list[dict[str, Any]], current: dict[str, dict[str, Any]]) -> str | None:
    """Why ``rows`` (a results folder) were not measured in the ``current`` environments (by
    scenario name), or None when every row was. Rows written without an environment count as
    another one."""
    for r in rows:
        env = r.get("environment")
        scenario = str(r.get("scenario"))
        here = current.get(scenario)
        if here is None:
            here = next(iter(current.values()), None)
            if here is None:
                return None
        if not isinstance(env, dict):
            return (
                f"line {r.get('method')}/{scenario}/seed {r.get('seed')} carries no environment "
                "(written by an older vfal)"
            )
        diffs = [
            f"{k}: {env.get(k)!r} on file, {here.get(k)!r} now"
            for k in PAIRING_KEYS
            if env.get(k) != here.get(k)
        ]
        if scenario in current and env.get("scenario_sha256") != here.get("scenario_sha256"):
            diffs.append(f"scenario '{scenario}' changed (its resolved fields' hash differs)")
        if diffs:
            return f"line {r.get('method')}/{scenario}/seed {r.get('seed')}: " + "; ".join(diffs)
    return None


def environment_md(rows: list[dict[str, Any]]) -> list[str]:
    """The report's section: each distinct environment of the rows, with its line count."""
    seen: dict[str, tuple[dict[str, Any], int]] = {}
    for r in rows:
        env = r.get("environment")
        env = (
            {k: v for k, v in env.items() if k != "scenario_sha256"}
            if isinstance(env, dict)
            else {}
        )
        key = json.dumps(env, sort_keys=True)
        e, n = seen.get(key, (env, 0))
        seen[key] = (e, n + 1)
    hashes: dict[str, set[str]] = {}
    for r in rows:
        env = r.get("environment")
        if isinstance(env, dict) and env.get("scenario_sha256"):
            hashes.setdefault(str(r.get("scenario")), set()).add(str(env["scenario_sha256"]))
    md = ["## Environment", ""]
    for name, hs in sorted(hashes.items()):
        if len(hs) > 1:
            md += [
                f"**Scenario '{name}' appears with {len(hs)} definitions (resolved-field "
                "hashes): its trials from different ones are not paired.**",
                "",
            ]
    if len(seen) > 1:
        md += [
            f"**These results were measured in {len(seen)} environments: trials from different "
            "ones are not paired.**",
            "",
        ]
    md += ["| lines | " + " | ".join(PAIRING_KEYS) + " |", "|---" * (len(PAIRING_KEYS) + 1) + "|"]
    for env, n in seen.values():
        if not env:
            md.append(f"| {n} | " + " | ".join(["(not recorded)"] * len(PAIRING_KEYS)) + " |")
            continue
        cells = []
        for k in PAIRING_KEYS:
            v = env.get(k)
            cells.append(f"`{v[:12]}`" if k == "git_commit" and isinstance(v, str) else str(v))
        md.append(f"| {n} | " + " | ".join(cells) + " |")
    return [*md, ""]
