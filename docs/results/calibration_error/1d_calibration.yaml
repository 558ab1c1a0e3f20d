name: 1d_calibration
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
  # Sensitivity run: a camera-to-robot calibration error drawn once per trial, per-axis
  # stds giving the magnitudes of the best hand-eye calibrations reported, 0.28 mm and
  # 0.25 deg (flange-based 3D hand-eye calibration with industrial 3D scanners, "the
  # hardware limit": arXiv 2407.16041): 0.28 / sqrt(3) and 0.25 / sqrt(3) per axis.
  # Everything else as the built-in scenario.
  calibration_error_mm: 0.16
  calibration_error_deg: 0.144
