name: 1d
description: 1D cable-driven base on a linear track, cylinder nut (paper main table, 1D).
base:
  kind: cable_1d
  cable:
    speed_mm_s: 40.0
nut:
  kind: cylinder
