#!/usr/bin/env bash
# Installs the project into .venv and runs the checks CI runs: ruff, mypy, then the fast tests.
source "$(dirname "$0")/_venv.sh"
.venv/bin/ruff check src tests benchmarks
.venv/bin/ruff format --check src tests benchmarks
.venv/bin/mypy src/vfal
.venv/bin/python -m pytest -q -n 2 "$@"
