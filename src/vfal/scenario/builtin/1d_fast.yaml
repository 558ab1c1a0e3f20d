name: 1d_fast
description: 1D cable-driven base at double speed (paper Experiment 4).
base:
  kind: cable_1d
  cable:
    speed_mm_s: 80.0
nut:
  kind: cylinder
