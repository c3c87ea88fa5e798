#!/usr/bin/env bash
# The main job, from a fresh machine: set up, then run the end-to-end demo.
# Usage: bash scripts/demo.sh [demo options]   (see: .venv/bin/skilladapt demo --help)
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
bash scripts/setup.sh
exec .venv/bin/skilladapt demo "$@"
