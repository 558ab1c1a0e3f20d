"""Test-wide settings, applied before any test module imports MuJoCo."""

import os

# Headless rendering on the CPU (Mesa); MuJoCo reads this at import.
os.environ.setdefault("MUJOCO_GL", "egl")
