#!/usr/bin/env bash
# Installs the project into .venv and runs the main job: the paper's main table in the simulated
# cell (30 paired trials per cell, about 8-10 minutes on 2 quiet cores; the full-size run is in
# docs/experiments.md). Results, report and plots go to runs/main/. Extra arguments are passed
# to `vfal bench`.
source "$(dirname "$0")/_venv.sh"
.venv/bin/vfal bench main --trials 30 --workers 2 --out runs/main "$@"
