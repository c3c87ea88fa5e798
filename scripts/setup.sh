#!/usr/bin/env bash
# Create or update the project's virtual environment (.venv) with everything the SDK, the
# simulation, the baselines and the tests need. Idempotent: a stamp of the inputs skips the
# install when nothing changed. Usage: bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=${SKILLADAPT_VENV:-$ROOT/.venv}
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3

stamp_inputs() { cat pyproject.toml scripts/setup.sh; "$PY" --version 2>&1; }
STAMP=$(stamp_inputs | sha256sum | cut -c1-16)

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV"
  "$PY" -m venv "$VENV"
fi
if [ -f "$VENV/.skilladapt-stamp" ] && [ "$(cat "$VENV/.skilladapt-stamp")" = "$STAMP" ] \
   && "$VENV/bin/python" -c "import skilladapt, torch, mujoco, cv2" >/dev/null 2>&1; then
  echo "[setup] $VENV is up to date"
  exit 0
fi
t0=$(date +%s)
# open3d (ICP baselines) links libusb-1.0, which the base image lacks.
if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "[setup] installing libusb-1.0-0 for open3d"
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
  else
    echo "[setup] warning: libusb-1.0 is missing and this is not root; open3d (ICP baselines) will not import" >&2
  fi
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
# torch first and pinned: 2.13.0 is a CPU build on these machines; an unpinned torch pulls CUDA.
"$VENV/bin/python" -m pip install -q "torch==2.13.0"
"$VENV/bin/python" -m pip install -q -e ".[dev,baselines,ray]"
# robosuite only for its Sawyer / Rethink MJCF and meshes: its own dependencies (opencv-python,
# numba, mink, pynput) are not needed and opencv-python would overwrite opencv-python-headless.
"$VENV/bin/python" -m pip install -q --no-deps "robosuite==1.5.2"
"$VENV/bin/python" -c "import skilladapt, torch, mujoco, cv2, open3d; print('[setup] torch', torch.__version__, '| mujoco', mujoco.__version__)"
echo "$STAMP" > "$VENV/.skilladapt-stamp"
echo "[setup] done in $(( $(date +%s) - t0 )) s"
