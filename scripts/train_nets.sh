#!/usr/bin/env bash
# Reproduce the shipped grasp networks (models/nets/) and their results table.
#
#   scripts/train_nets.sh            # everything; re-running resumes where it stopped
#   STAGES="eval table" scripts/train_nets.sh
#
# Stages: data, train, eval, bench, table. Seeds: training set 1, evaluation set 2 (never used in
# training), network initialisation / shuffling / augmentation 0, split 0.
# Schedule: the paper's (lr 0.01, /10 every 100 epochs, 400 epochs) scaled by SCALE (0.05: 20
# epochs, lr /10 at 5, 10, 15). See docs/des_lgcnn.md for the measured CPU cost.
# The defaults are the shipped weights' recorded configuration (test/test_train_script.py
# checks it against each checkpoint): SCALE 0.05 and one training thread (two threads sum
# in another order: the weights would differ in their last bits).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-.venv/bin/python}
export MUJOCO_GL=${MUJOCO_GL:-egl}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
DL=("$PY" -m des_lgcnn_grasp.cli)

DATA=${DATA:-data/grasp_synthetic_train}   # data/ and runs/ are git-ignored
EVAL_DATA=${EVAL_DATA:-data/grasp_synthetic_eval}
RUNS=${RUNS:-runs/grasp_nets}
NETS=${NETS:-models/nets}
N_TRAIN=${N_TRAIN:-6250}   # train split = 64 % (80 % of the objects, 80 % of their images) = 4000
N_EVAL=${N_EVAL:-1500}
TRAIN_SEED=${TRAIN_SEED:-1}
EVAL_SEED=${EVAL_SEED:-2}
SCALE=${SCALE:-0.05}
SIZE=${SIZE:-128}
THREADS=${THREADS:-1}
EPOCHS=${EPOCHS:-0}         # 0: 400 x SCALE (the paper's count); else this many epochs
SCHEDULE=${SCHEDULE:-step}  # step: the paper's lr / 10 steps; cosine: lr -> lr / 1000 over EPOCHS
KEEP=${KEEP:-last}          # best: ship the epoch best on the never-augmented IW validation split
PATIENCE=${PATIENCE:-0}     # stop after this many epochs without a better validation score
VAL_IMAGES=${VAL_IMAGES:-200}
MAX_TRAIN_IMAGES=${MAX_TRAIN_IMAGES:-0}  # 0: the whole training split; N: its first N images (the data ablation)
WORKERS=${WORKERS:-2}
STAGES=${STAGES:-"data train eval bench table"}
PRESET=${PRESET:-v2}        # the shipped nets were trained on v2; hard = the v3 clutter set
DEPTH=${DEPTH:-auto}        # auto: stereo depth where the set has it (v3), else perfect
# The training and evaluation sets share one catalogue, so the held-out families of the
# object-wise split are the same in both (hard sets derive it from --seed otherwise).
CATALOGUE_SEED=${CATALOGUE_SEED:-$([[ $PRESET == hard ]] && echo 3001)}
cat_args=(); [[ -n "$CATALOGUE_SEED" ]] && cat_args=(--catalogue-seed "$CATALOGUE_SEED")
ADAM_NETS=${ADAM_NETS:-grconvnet}
MODELS=${MODELS:-"des_lgcnn:rgbd des_lgcnn:d des_lgcnn:rgb ggcnn2:rgbd grconvnet:rgbd"}

has_stage() { [[ " $STAGES " == *" $1 "* ]]; }
mkdir -p "$RUNS" "$NETS"

if has_stage data; then
  [[ -f "$DATA/dataset.json" ]] || "${DL[@]}" dataset --preset "$PRESET" --out "$DATA" --n "$N_TRAIN" --seed "$TRAIN_SEED" "${cat_args[@]}" \
    --workers "$WORKERS" --json "$RUNS/dataset_train.json"
  [[ -f "$EVAL_DATA/dataset.json" ]] || "${DL[@]}" dataset --preset "$PRESET" --out "$EVAL_DATA" --n "$N_EVAL" --seed "$EVAL_SEED" "${cat_args[@]}" \
    --workers "$WORKERS" --json "$RUNS/dataset_eval.json"
fi

for spec in $MODELS; do
  name=${spec%%:*}; modality=${spec##*:}; run="$RUNS/${name}_${modality}"
  if has_stage train && [[ ! -f "$run/train.json" ]]; then
    resume=(); [[ -f "$run/last.pt" ]] && resume=(--resume)
    # GR-ConvNet diverges under the paper's SGD lr 0.01 (loss 4.3 -> 120 -> NaN in 20 steps); it
    # trains with its own paper's optimiser, Adam lr 1e-3, on the same epochs and lr steps. On
    # the hard set GG-CNN2 does not learn under SGD either (loss flat at 0.25, IW 0-3 % for 9
    # epochs): ADAM_NETS="grconvnet ggcnn2" gives it GG-CNN's own optimiser, Adam lr 1e-3.
    recipe=(); [[ " $ADAM_NETS " == *" $name "* ]] && recipe=(--optimizer adam --lr 0.001)
    "${DL[@]}" train --data "$DATA" --out "$run" --model "$name" --modality "$modality" \
      --input-size "$SIZE" --schedule-scale "$SCALE" --seed 0 --split-seed 0 --threads "$THREADS" --depth "$DEPTH" \
      --epochs "$EPOCHS" --schedule "$SCHEDULE" --keep "$KEEP" --patience "$PATIENCE" --val-images "$VAL_IMAGES" \
      --max-train-images "$MAX_TRAIN_IMAGES" \
      "${recipe[@]}" "${resume[@]}" --json "$run/train.json"
    cp "$run/model.pt" "$NETS/${name}_${modality}.pt"
    "${DL[@]}" export --weights "$NETS/${name}_${modality}.pt" --json "$run/export.json"
  fi
  if has_stage eval; then
    for split in iw ow; do
      # On the training set's own validation splits, and on the fresh evaluation set.
      "${DL[@]}" eval --weights "$NETS/${name}_${modality}.pt" --data "$DATA" --split "$split" \
        --split-seed 0 --depth "$DEPTH" --quiet --json "$RUNS/val/eval_${name}_${modality}_${split}.json"
      "${DL[@]}" eval --weights "$NETS/${name}_${modality}.pt" --data "$EVAL_DATA" --split "$split" \
        --fresh --depth "$DEPTH" --quiet --json "$RUNS/fresh/eval_${name}_${modality}_${split}.json"
    done
  fi
done

if has_stage bench; then
  "${DL[@]}" bench --input-size "$SIZE" --threads 2 --runs 100 --weights-dir "$NETS" --json results/grasp_nets.json
fi

if has_stage table; then
  "${DL[@]}" table --evals "$RUNS/fresh" --bench results/grasp_nets.json --out "$NETS/RESULTS.md" --quiet > /dev/null
  "${DL[@]}" table --evals "$RUNS/val" --bench results/grasp_nets.json --out "$RUNS/RESULTS_val.md" --quiet > /dev/null
  cat "$NETS/RESULTS.md"
fi
