#!/usr/bin/env bash
# Installs the project into .venv and runs the main job.
source "$(dirname "$0")/_venv.sh"
.venv/bin/vfal sim probe --scenario 1d "$@"
