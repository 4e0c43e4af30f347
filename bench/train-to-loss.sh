#!/usr/bin/env bash
# Training speed at equal validation loss: a baseline (10-step rollouts at batch 512 and lr 4e-4 with nothing
# else, the first stage of the previous default model) and the recipe (models/train-default.sh) from scratch,
# side by side on one core each so that both see the same machine at the same time, then how long each took to
# reach the other's validation δ MSE and at how many transitions per second. The two recipes validate differently (their rollout
# lengths, their shares of z from the prior), so every snapshot of both is scored afresh on one protocol
# (comet_train.score: 10 teacher-forced steps with z from the prior, the decoder as the runtime uses it).
#
# Usage: bench/train-to-loss.sh DATA OUT [MINUTES]   (MINUTES of training each, default 16)
# DATA: a `comet prep --onset-stop` folder, which models/train-default.sh needs; both train on it.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 DATA OUT [MINUTES]" >&2
  exit 2
fi
data=$(realpath "$1") out=$(realpath -m "$2") minutes=${3:-16}
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$root/models/.venv/bin/python"
if [ -e "$out/baseline" ] || [ -e "$out/recipe" ]; then
  echo "$0: $out already holds a run; give a new folder" >&2
  exit 2
fi
mkdir -p "$out"

# The baseline, one thread.
(cd "$root/models" && PYTHONPATH=. "$py" -m comet_train.train --data "$data" --out "$out/baseline" \
  --threads 1 --lr 4e-4 --log-every 5 --epochs 15 --max-minutes 55 --steps 10 --stop-minutes "$minutes" --keep-snapshots) \
  > "$out/baseline.log" 2>&1 &
# The recipe, one process of one thread; its compact state goes beside the run, not into models/train-run/.
COMET_PROCS=1 COMET_TRAIN_STATE="$out/recipe-state" "$root/models/train-default.sh" "$data" "$out/recipe" "$minutes" \
  --threads 1 > "$out/recipe.log" 2>&1 &
wait
for name in baseline recipe; do
  (cd "$root/models" && PYTHONPATH=. "$py" -m comet_train.score --data "$data" "$out/$name") > "$out/$name.score.jsonl"
done

PYTHONPATH="$root/models" "$py" - "$out" <<'PY'
import json, re, statistics, sys
from pathlib import Path

from comet_train.score import equal_loss

out = Path(sys.argv[1])
runs = {}
for name in ("baseline", "recipe"):
    log = [json.loads(line) for line in open(out / f"{name}.score.jsonl")]
    rates = [float(r) for r in re.findall(r"transitions/s (\d+)", (out / f"{name}.log").read_text())][1:]
    runs[name] = {"log": log, "transitions_per_s": statistics.median(rates)}

print("| recipe | transitions/s (median) | δ MSE at the end (common protocol) | 10 free-running steps (cm) | minutes |")
print("|---|---|---|---|---|")
for name, r in runs.items():
    last = r["log"][-1]
    print(f"| {name} | {r['transitions_per_s']:.0f} | {last['val_rec']:.4f} | {last['val_ar_pos_cm']:.2f} | "
          f"{last['minutes']:.1f} |")
lines, result = equal_loss({name: r["log"] for name, r in runs.items()})
print("\n".join(lines))
result["transitions_per_s"] = {k: r["transitions_per_s"] for k, r in runs.items()}
print(json.dumps(result))
PY
