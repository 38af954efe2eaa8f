#!/usr/bin/env bash
# The camera-only recipe on CPU, from a collected dataset to an evaluated policy (issue 17):
#   1. the block detector, trained on the dataset's table frames against the simulator's poses;
#   2. the object-pose policy (experiment=cpu) on the same dataset;
#   3. the two composed: the policy's object encoder reads the detector's view of the table image,
#      so at run time the policy reads only the table image, the EE pose and the prompt;
#   4. Table I for the composed policy and, beside it, the object-pose policy it came from.
# Usage: scripts/recipe_cpu_vision.sh DATASET [RUN_DIR]   (collect first, e.g. upp-collect collect=paper
# env.image_height_px=96 env.image_width_px=128). Settings: DETECTOR_STEPS (3000), POLICY_STEPS (36000),
# EPISODES per task (200), THREADS (1 each). Timings measured: docs/results.md, camera-only.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
BIN=${UPP_BIN:-.venv/bin}
export MUJOCO_GL=${MUJOCO_GL:-egl}
DATA=${1:?usage: $0 DATASET [RUN_DIR]}
RUN=${2:-outputs/recipe_cpu_vision}
DETECTOR_STEPS=${DETECTOR_STEPS:-3000}
POLICY_STEPS=${POLICY_STEPS:-36000}
EPISODES=${EPISODES:-200}
THREADS=${THREADS:-1}
mkdir -p "$RUN"
start=$(date +%s)

echo "== 1/4 detector ($DETECTOR_STEPS steps) and 2/4 object-pose policy ($POLICY_STEPS steps), side by side"
"$BIN/python" scripts/train_detector.py --data "$DATA" --out "$RUN/detector.pt" --steps "$DETECTOR_STEPS" \
  --threads "$THREADS" > "$RUN/detector.json" &
detector=$!
"$BIN/upp-train" experiment=cpu data.root="$DATA" trainer.max_steps="$POLICY_STEPS" torch_threads="$THREADS" \
  callbacks=default logger=csv trainer.enable_progress_bar=false hydra.run.dir="$RUN/policy"
wait "$detector"
echo "== trained in $(( ($(date +%s) - start) / 60 )) min"

echo "== 3/4 compose the camera-only policy"
"$BIN/python" scripts/camera_policy.py --policy "$RUN/policy/checkpoints/last.ckpt" --detector "$RUN/detector.pt" \
  --out "$RUN/camera.ckpt"

echo "== 4/4 Table I, $EPISODES episodes per task, noise_seed=0: camera-only, then the object-pose policy"
"$BIN/upp-eval" checkpoint="$RUN/camera.ckpt" suite.episodes_per_setting="$EPISODES" noise_seed=0 \
  hydra.run.dir="$RUN/eval_camera"
"$BIN/upp-eval" checkpoint="$RUN/policy/checkpoints/last.ckpt" suite.episodes_per_setting="$EPISODES" noise_seed=0 \
  hydra.run.dir="$RUN/eval_objects"
"$BIN/python" scripts/compare_evals.py "camera-only=$RUN/eval_camera/eval_table1.json" \
  "object poses=$RUN/eval_objects/eval_table1.json"
echo "== done in $(( ($(date +%s) - start) / 60 )) min"
