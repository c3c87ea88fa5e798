#!/usr/bin/env bash
# Create (or reuse) the separate virtual environment for the LeRobot integration tests.
#
# lerobot 0.4.x pins torch<2.11, the main venv has torch 2.13, so LeRobot lives in its own venv.
# PyPI hosts only CUDA builds of torch for Linux x86_64 (they run fine on a CPU-only machine); the
# CPU-only wheels on this machine (/opt/wheels) are torch 2.13/2.14, outside lerobot's pin. The venv is
# therefore ~8 GB and takes a few minutes to build the first time; later runs reuse it when its stamp
# (python version + pinned requirements + this script's version) matches.
#
# Usage:  scripts/lerobot_env.sh            # prints the venv's python on the last line of stdout
#         PY=$(scripts/lerobot_env.sh | tail -n1) && "$PY" -m pytest tests/lerobot -q
#
# Environment:
#   SKILLADAPT_LEROBOT_VENV    where the venv lives (default: $HOME/.cache/skilladapt/lerobot-venv)
#   SKILLADAPT_LEROBOT_PYTHON  interpreter to build it with (default: python3.11, else python3)
#   SKILLADAPT_LEROBOT_REBUILD=1  throw away a cached venv and build it again
# All progress goes to stderr; stdout carries only the python path.
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SKILLADAPT_LEROBOT_VENV:-$HOME/.cache/skilladapt/lerobot-venv}"
STAMP_VERSION=1

# lerobot 0.4.4: the newest 0.4.x patch (bug fixes over 0.4.0-0.4.3, same processor API).
# torch / torchvision are pinned to what lerobot 0.4.4's ranges resolve to, so the venv is reproducible.
REQUIREMENTS=(
  "lerobot==0.4.4"
  "torch==2.10.0"
  "torchvision==0.25.0"
  "pytest>=8,<10"
  "hypothesis>=6.100,<7"
)

log() { printf '[lerobot_env] %s\n' "$*" >&2; }

pick_python() {
  if [[ -n "${SKILLADAPT_LEROBOT_PYTHON:-}" ]]; then echo "$SKILLADAPT_LEROBOT_PYTHON"; return; fi
  local c
  for c in python3.11 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)' 2>/dev/null; then
      echo "$c"; return
    fi
  done
  log "need Python 3.11 (skilladapt requires >=3.11,<3.12); set SKILLADAPT_LEROBOT_PYTHON"; exit 2
}

BASE_PY="$(pick_python)"
PY_VERSION="$("$BASE_PY" -c 'import sys; print(".".join(map(str, sys.version_info[:3])))')"
STAMP_TEXT="v${STAMP_VERSION} python=${PY_VERSION} $(printf '%s ' "${REQUIREMENTS[@]}")"
STAMP_FILE="$VENV/.skilladapt-lerobot-stamp"

mkdir -p "$(dirname "$VENV")"
# One builder at a time (two CI jobs or shells sharing the cache).
exec 9>"$VENV.lock"
if command -v flock >/dev/null 2>&1; then flock 9; fi

venv_ok() {
  [[ -f "$STAMP_FILE" ]] && [[ "$(cat "$STAMP_FILE")" == "$STAMP_TEXT" ]] \
    && "$VENV/bin/python" -c 'import lerobot, torch, pytest, hypothesis' >/dev/null 2>&1
}

if [[ "${SKILLADAPT_LEROBOT_REBUILD:-0}" == 1 ]] || ! venv_ok; then
  start=$(date +%s)
  log "building $VENV with $BASE_PY ($PY_VERSION): ${REQUIREMENTS[*]}"
  rm -rf "$VENV"
  "$BASE_PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --upgrade "pip>=24" >&2
  "$VENV/bin/python" -m pip install --progress-bar off "${REQUIREMENTS[@]}" >&2
  "$VENV/bin/python" -c 'import lerobot, torch; print("[lerobot_env] torch", torch.__version__)' >&2
  printf '%s' "$STAMP_TEXT" >"$STAMP_FILE"
  log "built in $(( $(date +%s) - start )) s, $(du -sh "$VENV" 2>/dev/null | cut -f1)"
else
  log "reusing $VENV ($STAMP_TEXT)"
fi

# This checkout, without its dependencies (torch 2.13 etc. stay out of this venv). Re-done every time:
# the cached venv may have been built from another clone. setuptools is already there (lerobot needs it).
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
