#!/usr/bin/env bash
# Refreshes the lock: uv.lock (every package of every extra and group, at one version, with the
# hashes of every published file, for every platform and Python the project supports), then
# requirements/lock.txt, its export for the environment the Quickstart installs (the
# dependencies, the `dev` extra and the `bootstrap` group: installer and build backend), which
# scripts/_venv.sh installs with pip --require-hashes. Extra arguments go to `uv lock` (e.g.
# `--upgrade`, `--upgrade-package mujoco`; without them, locked versions that still satisfy
# pyproject.toml's ranges are kept). Run scripts/engine_check.py before committing a lock that
# moves MuJoCo (requirements/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
UV_VERSION=0.13.15
tools=.venv-tools
if [ ! -x "$tools/bin/uv" ] || [ "$("$tools/bin/uv" --version | cut -d' ' -f2)" != "$UV_VERSION" ]; then
  python3 -m venv "$tools"
  "$tools/bin/python" -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION"
fi
"$tools/bin/uv" lock --python 3.11 "$@"
"$tools/bin/uv" export --frozen --no-emit-project --extra dev --group bootstrap \
  --format requirements-txt --no-header -o requirements/lock.txt
