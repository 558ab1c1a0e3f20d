name: 3d_replan
description: Stiff motorised 3D slider on a piecewise-linear trajectory, cross-fin nut (paper main table, 3D).
base:
  kind: motor_3d
nut:
  kind: cross_fin
vision:
  # Fitted to the CAD estimator on the 3d scenario's rendered 320x240 frames with the camera's
  # D435-class depth noise: fit_position_noise_mm and fit_rotation_noise_deg of
  # MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/perception.py --json --frames 100 --scenario 3d --resolutions 320x240
  position_noise_mm: 0.167
  rotation_noise_deg: 0.205
controller:
  # Sensitivity run: the arm controller enforces its joint limits with Ruckig re-planning each
  # period (the default until 2026-12-15) instead of the saturating stage (docs/sim.md,
  # "The limit stage"). Everything else as the built-in scenario.
  limit_stage: replan
