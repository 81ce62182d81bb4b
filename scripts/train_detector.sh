#!/usr/bin/env bash
# Reproduce the target detector (docs/detector.md): render data, train, export, evaluate, bench.
#
#   scripts/train_detector.sh small   # the shipped models/nets/yolo_supply.{onnx,pt} (~15 min on
#                                     # one shared CPU core: ~2 min rendering, <= 10 min training)
#   scripts/train_detector.sh full    # the same recipe at full size (see PROJECTED below)
#
# Everything is seeded: training data seed 0, validation seed 1000, world-view check seed 2000,
# training seed 0, one torch thread. WORK (default /tmp/yolo_detector) holds data and runs.
set -euo pipefail

MODE="${1:-small}"
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PY:-$REPO/.venv/bin/python}"
WORK="${WORK:-/tmp/yolo_detector}"
export MUJOCO_GL="${MUJOCO_GL:-egl}" PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export PYTHONPATH="$REPO${PYTHONPATH:+:$PYTHONPATH}"
CLI=(nice -n 10 "$PY" -m des_lgcnn_grasp.yolo.cli)
cd "$REPO"

case "$MODE" in
  small)
    N_TRAIN=800; EPOCHS=9; MAX_MIN=9.5; OUT_ONNX=models/nets/yolo_supply.onnx ;;
  full)
    # PROJECTED (measured 1.0-1.4 s per batch-16 step on one shared core of this 2-core box,
    # 0.11 s per rendered image): 8000 images render in ~15 min; 8000 / 16 * 60 = 30000 steps
    # take ~8-12 h on one core (~1 h with 16 cores, minutes on a GPU).
    N_TRAIN=8000; EPOCHS=60; MAX_MIN=""; OUT_ONNX="$WORK/full/yolo_supply_full.onnx" ;;
  *)
    echo "usage: $0 [small|full]" >&2; exit 2 ;;
esac

"${CLI[@]}" dataset --out "$WORK/train_$MODE" --n "$N_TRAIN" --seed 0 --quiet
"${CLI[@]}" dataset --out "$WORK/val" --n 150 --seed 1000 --quiet
nice -n 10 "$PY" -m grasp_eval.world_views --out "$WORK/world" --n 100 --seed 2000 --quiet

"${CLI[@]}" train --data "$WORK/train_$MODE" --val "$WORK/val" --out "$WORK/run_$MODE" \
  --variant n --imgsz 320 --epochs "$EPOCHS" --batch 16 --optimizer adamw --lr 2e-3 \
  --val-every 4 --seed 0 --threads 1 ${MAX_MIN:+--max-minutes "$MAX_MIN"}

PT="${OUT_ONNX%.onnx}.pt"
"${CLI[@]}" export --checkpoint "$WORK/run_$MODE/last.pt" --onnx "$OUT_ONNX" --copy-pt "$PT" \
  --names models/nets/yolo_classes.txt

mkdir -p results
"${CLI[@]}" eval --model "$OUT_ONNX" --data "$WORK/val" --json "results/yolo_map_val_$MODE.json"
"${CLI[@]}" eval --model "$OUT_ONNX" --data "$WORK/world" --json "results/yolo_map_world_$MODE.json"
"${CLI[@]}" bench --model "$OUT_ONNX" --threads 1 2 --runs 100 --json "results/yolo_bench_$MODE.json"
