name: 2d_human_replan
description: Base pushed by hand in a plane with smooth random velocity (paper Experiment 8).
base:
  kind: human_2d
nut:
  kind: cylinder
vision:
  # Fitted to the CAD estimator on the 2d_human scenario's rendered 320x240 frames with the camera's
  # D435-class depth noise: fit_position_noise_mm and fit_rotation_noise_deg of
  # MUJOCO_GL=egl OMP_NUM_THREADS=1 python benchmarks/perception.py --json --frames 1000 --scenario 2d_human --resolutions 320x240
  position_noise_mm: 0.23
  rotation_noise_deg: 0.212
controller:
  # Sensitivity run: the arm controller enforces its joint limits with Ruckig re-planning each
  # period (the default until 2026-12-15) instead of the saturating stage (docs/sim.md,
  # "The limit stage"). Everything else as the built-in scenario.
  limit_stage: replan
