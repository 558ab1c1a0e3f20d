#!/usr/bin/env bash
# Installs the project into .venv and runs the checks CI runs: ruff, mypy, then the fast tests:
# everything but the real-time tests on two workers, then the real-time tests on their own
# (they hold 8 ms deadlines against loopback fakes and must not share the cores).
# Extra arguments select markers for both runs, e.g. `./scripts/test.sh -m slow`.
source "$(dirname "$0")/_venv.sh"
.venv/bin/ruff check src tests benchmarks scripts
.venv/bin/ruff format --check src tests benchmarks scripts
.venv/bin/mypy src/vfal
marks="not slow"
if [ "${1:-}" = "-m" ] && [ -n "${2:-}" ]; then
  marks="$2"
  shift 2
fi
# pytest exits 5 when a selection holds no test (e.g. no slow real-time test): not a failure.
run() { .venv/bin/python -m pytest -q "$@" || { rc=$?; [ "$rc" -eq 5 ] || exit "$rc"; }; }
run -n 2 -m "($marks) and not realtime" "$@"
run -p no:xdist -m "($marks) and realtime" "$@"
