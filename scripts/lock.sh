#!/usr/bin/env bash
# Refreshes requirements/lock.txt: every package of the environment the Quickstart installs
# (the project's dependencies and its `dev` extra, the installer and the build backend), at the
# newest versions pyproject.toml's ranges allow, with the hashes of every published file, for
# every platform and Python the project supports (uv's universal resolution). Extra arguments go
# to `uv pip compile` (e.g. `--upgrade-package mujoco`; without --upgrade, the versions already
# locked are kept where they still satisfy the ranges). Run scripts/engine_check.sh before
# committing a lock that moves MuJoCo (requirements/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
UV_VERSION=0.13.15
tools=.venv-tools
if [ ! -x "$tools/bin/uv" ] || [ "$("$tools/bin/uv" --version | cut -d' ' -f2)" != "$UV_VERSION" ]; then
  python3 -m venv "$tools"
  "$tools/bin/python" -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION"
fi
"$tools/bin/uv" pip compile pyproject.toml requirements/bootstrap.in --extra dev \
  --generate-hashes --universal --python-version 3.11 --annotation-style line \
  -o requirements/lock.txt "$@"
