#!/usr/bin/env bash
# The honest networks table on one evaluation set (issue 16): the shipped nets, any others, and
# the non-learned depth rule, under both protocols (project, ggcnn), image-wise (--fresh) and
# object-wise, with 95 % CIs, the strict row and McNemar tests against DES-LGCNN RGB-D.
#
#   EVAL_DATA=data/v3_eval OUT=results/grasp_eval_v3 \
#     EXTRA="runs/v3/des_lgcnn_rgbd/model.pt:v3" REFERENCE=v3 scripts/eval_honest.sh
#
# EXTRA: space-separated WEIGHTS:LABEL pairs; the shipped nets get SHIPPED_LABEL (v2: the set
# they were trained on). DEPTH: auto (stereo where the set has it), stereo or perfect. An eval
# whose JSON is already in OUT is not run again (delete it to redo it).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
export MUJOCO_GL=${MUJOCO_GL:-egl}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
DL=("$PY" -m des_lgcnn_grasp.cli)
EVAL_DATA=${EVAL_DATA:?set EVAL_DATA to an evaluation set never used in training}
OUT=${OUT:?set OUT to the results folder}
NETS=${NETS:-models/nets}
SHIPPED=${SHIPPED:-"des_lgcnn_rgbd des_lgcnn_d des_lgcnn_rgb ggcnn2_rgbd grconvnet_rgbd"}
SHIPPED_LABEL=${SHIPPED_LABEL:-v2}
EXTRA=${EXTRA:-}
REFERENCE=${REFERENCE:-$SHIPPED_LABEL}
DEPTH=${DEPTH:-auto}
THREADS=${THREADS:-1}
mkdir -p "$OUT"

runs=()
for net in $SHIPPED; do runs+=("$NETS/$net.pt:$SHIPPED_LABEL"); done
for pair in $EXTRA; do runs+=("$pair"); done
for protocol in project ggcnn; do
  for split in iw ow; do
    fresh=(); [[ $split == iw ]] && fresh=(--fresh)
    for pair in "${runs[@]}"; do
      weights=${pair%%:*}; label=${pair##*:}; stem=$(basename "${weights%.onnx}" .pt)
      [[ $stem == model ]] && stem=$(basename "$(dirname "$weights")")
      json="$OUT/eval_${stem}_${label}_${protocol}_${split}.json"
      [[ -f $json ]] || "${DL[@]}" eval --weights "$weights" --data "$EVAL_DATA" --split "$split" \
        "${fresh[@]}" --protocol "$protocol" --depth "$DEPTH" --label "$label" \
        --threads "$THREADS" --quiet --json "$json" > /dev/null
    done
    json="$OUT/eval_depth_rule_${protocol}_${split}.json"
    [[ -f $json ]] || "${DL[@]}" eval --baseline depth-rule --input-size 128 --data "$EVAL_DATA" \
      --split "$split" "${fresh[@]}" --protocol "$protocol" --depth "$DEPTH" --quiet \
      --json "$json" > /dev/null
  done
done
"${DL[@]}" table --evals "$OUT" --out "$OUT/TABLE.md" --reference-label "$REFERENCE" > /dev/null
cat "$OUT/TABLE.md"
