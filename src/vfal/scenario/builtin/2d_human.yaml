name: 2d_human
description: Base pushed by hand in a plane with smooth random velocity (paper Experiment 8).
base:
  kind: human_2d
nut:
  kind: cylinder
