#!/usr/bin/env bash
# Create (or reuse) the virtual environment of the LeRobot integration: Python 3.12, lerobot 0.6.1 (the
# newest release on the package index) with its dataset and training extras, and this whole project with
# its dependencies, the simulator included (the record -> train -> eval chain runs here).
#
# lerobot 0.6 needs Python >= 3.12 and torch < 2.12; the main venv is Python 3.11 with torch 2.13 (a CPU
# build on this machine), so LeRobot lives in its own venv. For Python 3.12 the package index has only
# CUDA builds of torch (they run fine on a CPU-only machine): the venv is ~8 GB and takes a few minutes
# to build the first time; later runs reuse it when its stamp (python version + pinned requirements +
# pyproject.toml + this script's version) matches.
#
# Usage:  scripts/lerobot_env.sh            # prints the venv's python on the last line of stdout
#         PY=$(scripts/lerobot_env.sh | tail -n1) && "$PY" -m pytest tests/lerobot -q
#
# Environment:
#   SKILLADAPT_LEROBOT_VENV    where the venv lives (default: $HOME/.cache/skilladapt/lerobot-venv-0.6)
#   SKILLADAPT_LEROBOT_PYTHON  interpreter to build it with (default: python3.12, else python3)
#   SKILLADAPT_LEROBOT_REBUILD=1  throw away a cached venv and build it again
# All progress goes to stderr; stdout carries only the python path.
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SKILLADAPT_LEROBOT_VENV:-$HOME/.cache/skilladapt/lerobot-venv-0.6}"
STAMP_VERSION=2

# lerobot 0.6.1 and the torch / torchvision its ranges resolve to, pinned so the venv is reproducible.
REQUIREMENTS=(
  "lerobot[dataset,training]==0.6.1"
  "torch==2.11.0"
  "torchvision==0.26.0"
  "pytest>=8,<10"
  "hypothesis>=6.100,<7"
)

log() { printf '[lerobot_env] %s\n' "$*" >&2; }

pick_python() {
  if [[ -n "${SKILLADAPT_LEROBOT_PYTHON:-}" ]]; then echo "$SKILLADAPT_LEROBOT_PYTHON"; return; fi
  local c
  # a pyenv shim may be on PATH without that version selected: try the installed interpreters too
  for c in python3.12 "$HOME"/.pyenv/versions/3.12*/bin/python3.12 python3.13 "$HOME"/.pyenv/versions/3.13*/bin/python3.13 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(0 if sys.version_info[:2] >= (3, 12) else 1)' 2>/dev/null; then
      echo "$c"; return
    fi
  done
  log "need Python >= 3.12 (lerobot 0.6 requires it); set SKILLADAPT_LEROBOT_PYTHON"; exit 2
}

BASE_PY="$(pick_python)"
PY_VERSION="$("$BASE_PY" -c 'import sys; print(".".join(map(str, sys.version_info[:3])))')"
PROJECT_HASH="$(sha256sum "$REPO_ROOT/pyproject.toml" | cut -c1-16)"
STAMP_TEXT="v${STAMP_VERSION} python=${PY_VERSION} $(printf '%s ' "${REQUIREMENTS[@]}")project=${PROJECT_HASH}"
STAMP_FILE="$VENV/.skilladapt-lerobot-stamp"

mkdir -p "$(dirname "$VENV")"
# One builder at a time (two CI jobs or shells sharing the cache).
exec 9>"$VENV.lock"
if command -v flock >/dev/null 2>&1; then flock 9; fi

venv_ok() {
  [[ -f "$STAMP_FILE" ]] && [[ "$(cat "$STAMP_FILE")" == "$STAMP_TEXT" ]] \
    && "$VENV/bin/python" -c 'import importlib.util as u, lerobot, torch, pytest, hypothesis, mujoco, gymnasium
assert u.find_spec("robosuite")  # its assets only: importing robosuite itself needs numba, not installed' >/dev/null 2>&1
}

if [[ "${SKILLADAPT_LEROBOT_REBUILD:-0}" == 1 ]] || ! venv_ok; then
  start=$(date +%s)
  log "building $VENV with $BASE_PY ($PY_VERSION): ${REQUIREMENTS[*]}"
  rm -rf "$VENV"
  "$BASE_PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --upgrade "pip>=24" >&2
  "$VENV/bin/python" -m pip install --progress-bar off "${REQUIREMENTS[@]}" >&2
  # the whole project with its dependencies (the simulator, the baselines, Gymnasium); torch stays at the
  # pin above (the project allows >=2.4,<2.14). robosuite only for its Sawyer / Rethink models, as in
  # scripts/setup.sh.
  "$VENV/bin/python" -m pip install --progress-bar off -e "$REPO_ROOT[baselines,gym]" "torch==2.11.0" >&2
  "$VENV/bin/python" -m pip install --progress-bar off --no-deps "robosuite==1.5.2" >&2
  "$VENV/bin/python" -c 'import lerobot, torch; print("[lerobot_env] torch", torch.__version__)' >&2
  printf '%s' "$STAMP_TEXT" >"$STAMP_FILE"
  log "built in $(( $(date +%s) - start )) s, $(du -sh "$VENV" 2>/dev/null | cut -f1)"
else
  log "reusing $VENV ($STAMP_TEXT)"
fi

# This checkout (its dependencies are in the venv since the build, keyed by pyproject.toml's hash). Re-done
# when the venv points at another clone (a cached venv may have been built from one). setuptools is
# already there (lerobot needs it).
if ! "$VENV/bin/python" - "$REPO_ROOT" >/dev/null 2>&1 <<'PYEOF'
import os, sys, skilladapt, skilladapt.integrations
root = os.path.realpath(sys.argv[1])
ok = os.path.realpath(skilladapt.__file__).startswith(root + os.sep) and \
     os.path.realpath(skilladapt.integrations.__file__).startswith(root + os.sep)
sys.exit(0 if ok else 1)
PYEOF
then
  log "installing $REPO_ROOT (editable, --no-deps)"
  pip_log="$(mktemp)"
  if ! "$VENV/bin/python" -m pip install --no-deps --no-build-isolation -e "$REPO_ROOT" >"$pip_log" 2>&1; then
    cat "$pip_log" >&2; rm -f "$pip_log"
    log "could not install $REPO_ROOT into $VENV"; exit 1
  fi
  rm -f "$pip_log"
fi

echo "$VENV/bin/python"
