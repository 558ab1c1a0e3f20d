name: 1d_occluded_insertion
description: The 1D base with the camera's view blocked for 0.5 s during the insertion (contact at 2.6-3.1 s, completion about 3 s later on 1d).
base:
  kind: cable_1d
nut:
  kind: cylinder
occlusions:
  - {start_s: 3.5, duration_s: 0.5}
vision:
  # 1d's fit (the same base, camera and nut; benchmarks/perception.py, 1d).
  position_noise_mm: 0.156
  rotation_noise_deg: 0.206
