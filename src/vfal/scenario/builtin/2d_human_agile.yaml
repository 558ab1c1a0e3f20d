name: 2d_human_agile
description: Hand-pushed 2D base, faster and burstier than 2d_human (twice the RMS speed, half the correlation time).
base:
  kind: human_2d
  human:
    # 2d_human's hand at twice the RMS speed with half the correlation time: direction and
    # speed change twice as fast, the accelerations four times as large.
    speed_rms_mm_s: 40.0
    correlation_time_s: 0.5
nut:
  kind: cylinder
vision:
  # 2d_human's fit (the same base, camera and nut; benchmarks/perception.py, 2d_human).
  position_noise_mm: 0.23
  rotation_noise_deg: 0.212
