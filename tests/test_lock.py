"""The lock: uv.lock beside pyproject.toml, requirements/lock.txt its export (what the Quickstart
installs with pip --require-hashes), and this environment installed from it."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOCK_TXT = ROOT / "requirements" / "lock.txt"
EXPORT = [
    "export",
    "--frozen",
    "--no-emit-project",
    "--extra",
    "dev",
    "--group",
    "bootstrap",
    "--format",
    "requirements-txt",
    "--no-header",
]  # fmt: skip  (the arguments of scripts/lock.sh)


def _pins() -> dict[str, list[tuple[str, str]]]:
    """name -> [(version, marker)] of requirements/lock.txt."""
    out: dict[str, list[tuple[str, str]]] = {}
    for line in LOCK_TXT.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.-]+)==([^ ;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$", line)
        if m:
            out.setdefault(m[1].lower(), []).append((m[2], (m[3] or "").strip()))
    return out


def test_every_pin_is_exact_and_hashed() -> None:
    text = LOCK_TXT.read_text()
    entries = re.split(r"\n(?=[A-Za-z0-9])", text.strip())
    assert len(entries) > 50  # the whole environment, not a few top-level names
    for e in entries:
        assert "==" in e.splitlines()[0] and "--hash=sha256:" in e, e.splitlines()[0]


def test_the_installed_file_is_the_export_of_uv_lock() -> None:
    uv = shutil.which("uv", path=str(Path(sys.executable).parent))
    if uv is None:
        pytest.skip("uv is not installed in this environment (the dev extra brings it)")
    out = subprocess.run([uv, *EXPORT], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out == LOCK_TXT.read_text(), "requirements/lock.txt is stale: run scripts/lock.sh"


@pytest.mark.parametrize("dist", ["mujoco", "numpy", "scipy", "pydantic", "gymnasium"])
def test_this_environment_has_the_locked_versions(dist: str) -> None:
    pins = _pins()[dist]
    # A marker-free pin, or the one for this Python (the lock splits numpy/scipy at 3.12).
    py = sys.version_info
    versions = [
        v for v, marker in pins
        if not marker
        or ("< '3.12'" in marker and py < (3, 12))
        or (">= '3.12'" in marker and py >= (3, 12))
    ]  # fmt: skip
    assert metadata.version(dist) in versions
