name: 3d
description: Stiff motorised 3D slider on a piecewise-linear trajectory, cross-fin nut (paper main table, 3D).
base:
  kind: motor_3d
nut:
  kind: cross_fin
