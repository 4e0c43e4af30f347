#!/usr/bin/env bash
# Trains the default model in the six stages the committed one went through (models/README.md, "Training"):
# each stage resumes from OUT/last.pt with new rollout settings. Budgets are in training minutes (the
# checkpoint's clock, cumulative); on a GPU pass --device cuda and the budgets are far more than needed.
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
