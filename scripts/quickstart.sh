#!/usr/bin/env bash
# The embedded default job, on CPU: collect a small demonstration dataset with the scripted
# experts, train the `cpu` preset on it, evaluate it on the Table I suite and print the table.
# ~20-35 min on 2 CPU cores, depending on the CPU (measured runs: docs/results.md, Timing).
# Outputs go to outputs/quickstart/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
BIN=${UPP_BIN:-.venv/bin}
export MUJOCO_GL=${MUJOCO_GL:-egl}
OUT=outputs/quickstart
STEPS=${UPP_QUICKSTART_STEPS:-6000}
EPISODES=${UPP_QUICKSTART_EPISODES:-50}
start=$(date +%s)

echo "== 1/3 collect: 80 displacement, 80 grouping, 60 singulation expert demonstrations"
"$BIN/upp-collect" name=quickstart collect.episodes.displacement=80 collect.episodes.grouping=80 \
  collect.episodes.singulation=60 env.image_height_px=96 env.image_width_px=128 \
  hydra.run.dir="$OUT/collect"

echo "== 2/3 train: experiment=cpu for $STEPS steps"
"$BIN/upp-train" experiment=cpu data.root=outputs/datasets/quickstart trainer.max_steps="$STEPS" \
  callbacks=default logger=csv trainer.enable_progress_bar=false hydra.run.dir="$OUT/train"

echo "== 3/3 evaluate on table1 ($EPISODES episodes per task)"
"$BIN/upp-eval" checkpoint="$OUT/train/checkpoints/last.ckpt" suite.episodes_per_setting="$EPISODES" \
  hydra.run.dir="$OUT/eval"

echo "== done in $(( ($(date +%s) - start) / 60 )) min: $OUT/eval/eval_table1.md, videos in $OUT/eval/videos/"
