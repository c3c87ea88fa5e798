#!/usr/bin/env bash
# The LeRobot experiment of docs/lerobot.md for one task: record demonstrations, train the committed
# state-only ACT with lerobot-train, and evaluate it at the skill grasp and at new grasps with no,
# learned and exact correction (20 test episodes per cell); the cells' records go to
# $OUT/eval/<cell>.json and the whole table to docs/results/lerobot_<task>.json.
#
# Usage: bash scripts/lerobot_experiment.sh TASK [CELL ...]
#   CELL: skill_none sampled_none sampled_oracle sampled_learned sampled_learned0 (default: all five;
#   learned0 uses every alignment, with no confidence gate; `trained`: stop after training). Each step is skipped when its output exists,
#   so a second call resumes. Environment: OUT (default out/lerobot/TASK), EPISODES (recorded, 100),
#   EVAL_TASKS (the tasks the policy is evaluated on, default TASK; the peg's: "peg_4mm peg_12mm"),
#   EVAL_EPISODES (20), IMAGE_SIZE (the recorded external camera's "H W", default "0 0": none),
#   CONFIG (the lerobot-train config, integrations/lerobot/configs/act_state.json; act_image.json
#   also looks at the camera, with IMAGE_SIZE="96 128"), MODALITY (learned models' streams, depth), ARTIFACTS (models cache,
#   artifacts/models; the learned cells train the object's models there on first use), RESULT
#   (default docs/results/lerobot_TASK.json).
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1
TASK=${1:?usage: lerobot_experiment.sh TASK [CELL ...]}
shift
CELLS=("$@")
[ ${#CELLS[@]} -gt 0 ] || CELLS=(skill_none sampled_none sampled_oracle sampled_learned sampled_learned0)
OUT=${OUT:-out/lerobot/$TASK}
EPISODES=${EPISODES:-100}
EVAL_EPISODES=${EVAL_EPISODES:-20}
MODALITY=${MODALITY:-depth}
ARTIFACTS=${ARTIFACTS:-artifacts/models}
EVAL_TASKS=${EVAL_TASKS:-$TASK}
RESULT=${RESULT:-docs/results/lerobot_$TASK.json}
IMAGE_SIZE=${IMAGE_SIZE:-0 0}
CONFIG=${CONFIG:-integrations/lerobot/configs/act_state.json}
PY=$(bash scripts/lerobot_env.sh | tail -n1)
BIN=$(dirname "$PY")
mkdir -p "$OUT/eval"

if [ ! -f "$OUT/record.json" ]; then
    start=$(date +%s)
    "$PY" -m skilladapt.cli record --task "$TASK" --episodes "$EPISODES" --out "$OUT/dataset" --image-size $IMAGE_SIZE
    echo "{\"seconds\": $(($(date +%s) - start))}" >"$OUT/record.json"
fi
MODEL=$OUT/train/checkpoints/last/pretrained_model
if [ ! -f "$MODEL/config.json" ]; then
    rm -rf "$OUT/train"
    start=$(date +%s)
    "$BIN/lerobot-train" --config_path="$CONFIG" \
        --dataset.repo_id="skilladapt/$TASK" --dataset.root="$OUT/dataset" --output_dir="$OUT/train"
    echo "{\"seconds\": $(($(date +%s) - start))}" >"$OUT/train.json"
fi
[ "${CELLS[*]}" = trained ] && exit 0
for task in $EVAL_TASKS; do
mkdir -p "$OUT/eval/$task"
for cell in "${CELLS[@]}"; do
    [ -f "$OUT/eval/$task/$cell.json" ] && continue
    case $cell in
        skill_none) a=(--grasp skill --aligner none) ;;
        sampled_none) a=(--grasp sampled --aligner none) ;;
        sampled_oracle) a=(--grasp sampled --aligner oracle) ;;
        sampled_learned) a=(--grasp sampled --aligner learned --modality "$MODALITY" --artifacts "$ARTIFACTS") ;;
        sampled_learned0) a=(--grasp sampled --aligner learned --modality "$MODALITY" --artifacts "$ARTIFACTS"
            --min-confidence 0) ;;
        *) echo "unknown cell $cell" >&2; exit 2 ;;
    esac
    "$PY" -m skilladapt.cli eval-policy --policy "$MODEL" --task "$task" --episodes "$EVAL_EPISODES" \
        --split test "${a[@]}" --out "$OUT/eval/$task/$cell.json"
done
done
"$PY" -m skilladapt.sim.experiments.lerobot_report "$OUT" --recorded "$TASK" --modality "$MODALITY" \
    --config "$CONFIG" --image-size $IMAGE_SIZE --out "$RESULT"
