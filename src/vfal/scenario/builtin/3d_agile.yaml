name: 3d_agile
description: The motorised 3D stage at twice its speed and acceleration, so every direction change comes twice as fast (cross-fin nut).
base:
  kind: motor_3d
  motor:
    # 3d's trajectory with every segment velocity doubled (speed_scale 0.8-1.2 -> 1.6-2.4)
    # and the stage's acceleration doubled, so each direction change keeps its shape in time.
    speed_scale: {low: 1.6, high: 2.4}
    acceleration_mm_s2: 400.0
nut:
  kind: cross_fin
vision:
  # 3d's fit (the same base, camera and nut; benchmarks/perception.py, 3d).
  position_noise_mm: 0.167
  rotation_noise_deg: 0.205
