name: 1d_replan
description: 1D cable-driven base on a linear track, cylinder nut (paper main table, 1D).
base:
  kind: cable_1d
  cable:
    speed_mm_s: 40.0
nut:
  kind: cylinder
vision:
  # Fitted to the CAD estimator on the 1d scenario's rendered 320x240 frames with the camera's
  # D435-class depth noise, the carriage starting upstream (since 2026-12-15; before: 0.084 mm
  # and 0.121 deg, from its nominal position): fit_position_noise_mm and fit_rotation_noise_deg of
  # MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/perception.py --json --frames 100 --scenario 1d --resolutions 320x240
  position_noise_mm: 0.156
  rotation_noise_deg: 0.206
controller:
  # Sensitivity run: the arm controller enforces its joint limits with Ruckig re-planning each
  # period (the default until 2026-12-15) instead of the saturating stage (docs/sim.md,
  # "The limit stage"). Everything else as the built-in scenario.
  limit_stage: replan
