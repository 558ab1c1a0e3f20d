name: fixed
description: Fixed base on the table, cylinder nut (paper Experiment 7, force signature).
base:
  kind: fixed
nut:
  kind: cylinder
