#!/usr/bin/env bash
# The CPU headline: train configs/slotnet_cpu_tiny.yaml on the 50 non-evaluation tasks (rendered with
# photometric jitter and the pick object in the start frame), then evaluate on the paper's 9
# evaluation tasks, never seen in training, in that style and in the plain style.
# About 3 min of data generation + 13 min of training + 1 min of evaluation on 2 CPU cores.
#   bash benchmarks/heldout_unseen_tasks.sh [WORKDIR]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-runs/heldout_unseen_tasks}
B=${BIN:-.venv/bin}
mkdir -p "$W"
mapfile -t TRAIN_TASKS < <($B/python -c "from datagen.tasks import all_tasks
for t in all_tasks():
    if not t.eval_task: print('--task=' + t.name)")
mapfile -t EVAL_TASKS < <($B/python -c "from datagen.tasks import eval_tasks
for t in eval_tasks(): print('--task=' + t.name)")
STYLE=(canvas.photometric_jitter=true canvas.video_fraction=1.0)
COMMON=(canvas.size=256 "canvas.scale=[0.5,0.8]" --no-progress)
$B/datagen build "${TRAIN_TASKS[@]}" --out "$W/train" "${COMMON[@]}" num_sources=7 per_slot=2 seed=0 workers=2 "${STYLE[@]}"
$B/datagen build "${EVAL_TASKS[@]}" --out "$W/unseen_style" "${COMMON[@]}" num_sources=14 per_slot=1 seed=7 "${STYLE[@]}"
$B/datagen build "${EVAL_TASKS[@]}" --out "$W/unseen_plain" "${COMMON[@]}" num_sources=14 per_slot=1 seed=7
$B/train slotnet --config configs/slotnet_cpu_tiny.yaml data.train="$W/train" data.val="$W/train" output_dir="$W/run"
# every split of the unseen-task folders (the model saw none of them); the test split of the training tasks
$B/slotnet evaluate --data "$W/unseen_style/*.tar" --data "$W/unseen_plain/*.tar" --data "$W/train" --split test \
    --checkpoint "$W/run/best" --baselines image-diff,object-mask --json "$W/eval.json" --markdown "$W/eval.md"
