#!/usr/bin/env bash
# Trains the default model in the eleven stages the committed one went through (models/README.md, "Training"):
# each stage resumes from OUT/last.pt (stage 11: OUT/stage11/last.pt) with new rollout settings. Budgets are in
# training minutes (the checkpoint's clock, cumulative); on a GPU pass --device cuda and the budgets are far more
# than needed.
# Usage: models/train-default.sh DATA OUT [extra train arguments, e.g. --device cuda]
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 DATA OUT [train arguments...]" >&2
  exit 2
fi
data=$(realpath "$1") out=$(realpath -m "$2")
shift 2
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
py=.venv/bin/python
export PYTHONPATH=.
train() { "$py" -m comet_train.train --data "$data" --out "$out" --threads 1 --lr 4e-4 --log-every 5 "$@"; }
# 1. 10-step rollouts: teacher forcing, a ramp, then free running.
train --epochs 15 --max-minutes 55 --steps 10 "$@"
# 2-3. 20-step free-running rollouts.
train --resume --epochs 60 --max-minutes 79 --steps 20 --tf-until 0 --ramp-until 0 "$@"
# 4. Half the samples decode with z ~ N(0, I), as at run time, so the intention must steer.
train --resume --epochs 60 --max-minutes 87 --steps 20 --tf-until 0 --ramp-until 0 --prior-z-frac 0.5 "$@"
# 5. 30-step rollouts, three quarters with the prior z; the learning rate decays over the last 20 %.
train --resume --epochs 80 --max-minutes 175 --steps 30 --tf-until 0 --ramp-until 0 --prior-z-frac 0.75 "$@"
# 6. Drift pool: 256 goal-free free-running rollouts kept across iterations (started up to 15 cm above or below
#    their data height) get the ground loss, so the decoder learns to come back to the floor. The committed run
#    resumed stage 6 from stage 5's checkpoint at 166.6 minutes (stage 5 stopped there).
train --resume --epochs 80 --max-minutes 227 --steps 20 --tf-until 0 --ramp-until 0 --prior-z-frac 0.75 --lr 1e-4 \
  --decay-from 0.9 --drift-pool 256 --drift-steps 10 --drift-life-s 10 --drift-perturb-m 0.15 --w-ground 20 "$@"
# 7-9. Drift pool 2: rollouts also start at clips' first frames, every foot joint pays for going under the
#    floor, the pool lives 2 minutes (20 frames a step without gradients, 10 with) and half of it walks to pelvis
#    goals with the runtime's guidance. Stage 7 was planned to 288 minutes and stopped at 259.7; stage 8 runs half
#    the pool with RGF (the committed reference, models/rgf-walk-gmm.json) and asks walkers for pace, stopped at
#    287.5; stage 9 asks only the RGF share for pace and weighs the ground loss higher.
rgf="$here/rgf-walk-gmm.json"
[ -f "$rgf" ] || { echo "$0: $rgf is missing (fit it: python -m comet_train.gmm, models/README.md)" >&2; exit 1; }
pool2=(--steps 20 --tf-until 0 --ramp-until 0 --prior-z-frac 0.75 --lr 5e-5 --w-floor 2000 --rest-start-frac 0.2
  --drift-pool 256 --drift-steps 10 --drift-skip 20 --drift-life-s 120 --drift-perturb-m 0.15 --drift-goal-frac 0.5
  --drift-guidance 7 0.5)
train --resume --epochs 80 --max-minutes 288 --stop-minutes 259.7 --decay-from 0.85 "${pool2[@]}" --w-ground 40 "$@"
train --resume --epochs 80 --max-minutes 305 --stop-minutes 287.5 --decay-from 0.95 "${pool2[@]}" --w-ground 40 \
  --drift-rgf "$rgf" --drift-rgf-frac 0.5 --w-progress 2 --progress-mps 0.6 "$@"
train --resume --epochs 80 --max-minutes 313 --decay-from 0.95 "${pool2[@]}" --w-ground 60 \
  --drift-rgf "$rgf" --drift-rgf-frac 0.5 --w-progress 2 --progress-mps 0.6 --progress-rgf-only "$@"
# 10. The nearest-frame loss on the pool (every joint's distance to the closest of 60,000 training frames), with
#     snapshots kept; the shipped weights are the mean of the snapshots from 354 to 382 training minutes (the
#     committed run, on two threads, was stopped at 392): CKPT/stage10.pt, which stage 11 starts from.
train --resume --epochs 80 --max-minutes 430 --stop-minutes 392 --decay-from 0.9 "${pool2[@]}" --w-ground 60 \
  --drift-rgf "$rgf" --drift-rgf-frac 0.5 --w-progress 2 --progress-mps 0.6 --progress-rgf-only --w-nearest 30 --threads 2 \
  --keep-snapshots "$@"
"$py" -m comet_train.average --run "$out" --from-minutes 354 --to-minutes 382 --out "$out/stage10.pt" --data "$data"
# 11. From the stage-10 model file (comet_train.from_onnx: the decoder as exported, a fresh encoder trained alone
#     for the first 10 minutes): a pool that lives 10 minutes of motion and moves 6 s of it an iteration
#     (--drift-skip 170), the nearest-frame loss at 100 and 30 % of the pool under RGF. The shipped weights are the
#     mean of the snapshots from 439 to 456 training minutes (the committed run was stopped at 463.8):
#     CKPT/stage11.pt, the checkpoint to export.
"$py" -m comet_train.export --checkpoint "$out/stage10.pt" --data "$data" --out "$out/stage10/comet.onnx"
[ -f "$out/stage11/last.pt" ] || "$py" -m comet_train.from_onnx --onnx "$out/stage10/comet.onnx" --out "$out/stage11"
# (An argument given twice counts once, the later: this --out replaces the helper's.)
train --out "$out/stage11" --resume --threads 2 --lr 5e-5 --epochs 200 --max-minutes 492 --stop-minutes 463.8 \
  --decay-from 0.99 "${pool2[@]}" --w-ground 60 \
  --drift-skip 170 --drift-life-s 600 --drift-rgf "$rgf" --drift-rgf-frac 0.3 --w-progress 2 --progress-mps 0.6 \
  --progress-rgf-only --w-nearest 100 --keep-snapshots --encoder-warmup-minutes 10 "$@"
"$py" -m comet_train.average --run "$out/stage11" --from-minutes 439 --to-minutes 456 --out "$out/stage11.pt" --data "$data"
