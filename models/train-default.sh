#!/usr/bin/env bash
# Trains the default model in the stages the committed one went through (models/README.md, "Training"):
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
