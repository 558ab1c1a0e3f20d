# Sourced by the Quickstart scripts: creates .venv with python3 and installs exactly the
# versions of requirements/lock.txt, the export of uv.lock (hash-checked), then the project itself (editable, without
# dependencies). A .venv made from another lock file is made anew, so a checkout always runs in
# the environment its lock file names. requirements/README.md says how to refresh the lock.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
lock=requirements/lock.txt
want=$(python3 -c 'import hashlib, sys; print(hashlib.sha256(open(sys.argv[1], "rb").read()).hexdigest())' "$lock")
stamp=.venv/.vfal-lock-sha256
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  rm -rf .venv
  python3 -m venv .venv
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --require-hashes \
    --no-deps -r "$lock"
  echo "$want" > "$stamp"
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps \
  --no-build-isolation -e .
export MUJOCO_GL="${MUJOCO_GL:-egl}"
