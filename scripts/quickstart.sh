#!/usr/bin/env bash
# The embedded default job, on CPU: collect a small demonstration dataset with the scripted
# experts, train the `cpu` preset on it, evaluate it on the Table I suite, evaluate the shipped
# policy cpu_x5_ft (upp/weights/cpu_x5_ft/MODEL_CARD.md) on the same episodes and print both side by side.
# ~13 min on a quiet 2-core AVX-512 EPYC, 20-35 min on AVX2-only ones (docs/results.md, Timing); the
# shipped policy's evaluation (the first 20 of the episodes per task) adds ~1.5 min. Outputs go to
# outputs/quickstart/.
# UPP_QUICKSTART_SHIPPED=0 skips the shipped policy; UPP_QUICKSTART_SHIPPED_EPISODES (default 20 per task, ~1.5 min) sets its episodes.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
BIN=${UPP_BIN:-.venv/bin}
export MUJOCO_GL=${MUJOCO_GL:-egl}
OUT=outputs/quickstart
STEPS=${UPP_QUICKSTART_STEPS:-6000}
EPISODES=${UPP_QUICKSTART_EPISODES:-50}
SHIPPED=${UPP_QUICKSTART_SHIPPED:-cpu_x5_ft}
SHIPPED_EPISODES=${UPP_QUICKSTART_SHIPPED_EPISODES:-20}
start=$(date +%s)

echo "== 1/4 collect: 80 displacement, 80 grouping, 60 singulation expert demonstrations"
"$BIN/upp-collect" name=quickstart collect.episodes.displacement=80 collect.episodes.grouping=80 \
  collect.episodes.singulation=60 env.image_height_px=96 env.image_width_px=128 \
  hydra.run.dir="$OUT/collect"

echo "== 2/4 train: experiment=cpu for $STEPS steps"
"$BIN/upp-train" experiment=cpu data.root=outputs/datasets/quickstart trainer.max_steps="$STEPS" \
  callbacks=default logger=csv trainer.enable_progress_bar=false hydra.run.dir="$OUT/train"

echo "== 3/4 evaluate on table1 ($EPISODES episodes per task)"
"$BIN/upp-eval" checkpoint="$OUT/train/checkpoints/last.ckpt" suite.episodes_per_setting="$EPISODES" \
  hydra.run.dir="$OUT/eval"

if [ "$SHIPPED" != 0 ]; then
  echo "== 4/4 evaluate the shipped policy $SHIPPED on the first $SHIPPED_EPISODES of these episodes per task"
  shipped_start=$(date +%s)
  "$BIN/upp-eval" checkpoint="$SHIPPED" suite.episodes_per_setting="$SHIPPED_EPISODES" videos_per_setting=0 \
    hydra.run.dir="$OUT/eval_shipped"
  echo "== Table I, success % [Wilson 95 %]: the quickstart's policy, the shipped $SHIPPED here, and"
  echo "   $SHIPPED's model card (shipped evaluation in $(( $(date +%s) - shipped_start )) s)"
  "$BIN/python" scripts/compare_evals.py "quickstart ($STEPS steps)=$OUT/eval/eval_table1.json" \
    "$SHIPPED (here)=$OUT/eval_shipped/eval_table1.json" --shipped "$SHIPPED"
  "$BIN/python" -c "import upp.weights as w, sys; print('  ', sys.argv[1] + ':', w.golden(sys.argv[1])['summary'])" "$SHIPPED"
  echo "   The cpu preset's full recipe (550 demos + 2 takeover rounds, 36,000 steps): 48 / 31 / 71 %;"
  echo "   the paper (real robot): 85 / 70 / 65 %. Card: python -m upp.weights --card $SHIPPED"
fi

echo "== done in $(( ($(date +%s) - start) / 60 )) min: $OUT/eval/eval_table1.md, videos in $OUT/eval/videos/"
