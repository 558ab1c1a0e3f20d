#!/usr/bin/env bash
# Installs the project into .venv and runs the main job: the paper's main table in the simulated
# cell at full size (100 paired trials per cell, 1000 trials: 2 min 21 s on 2 quiet cores with
# MuJoCo 4.2.0, plus about a minute for a first install; every table is in
# docs/experiments.md). Results, report and plots go to runs/main/. Extra arguments are passed
# to `vfal bench`.
source "$(dirname "$0")/_venv.sh"
.venv/bin/vfal bench main --trials 100 --workers 2 --out runs/main "$@"
