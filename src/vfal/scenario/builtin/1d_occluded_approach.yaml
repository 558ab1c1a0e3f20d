name: 1d_occluded_approach
description: The 1D base with the camera's view blocked for 0.8 s during the approach (VFAL's contact comes at 2.6-3.1 s on 1d).
base:
  kind: cable_1d
nut:
  kind: cylinder
occlusions:
  - {start_s: 1.0, duration_s: 0.8}
vision:
  # 1d's fit (the same base, camera and nut; benchmarks/perception.py, 1d).
  position_noise_mm: 0.156
  rotation_noise_deg: 0.206
