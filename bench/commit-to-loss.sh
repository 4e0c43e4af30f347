#!/usr/bin/env bash
# Training speed at equal validation loss between another commit's trainer and this one, from scratch, side by
# side on one core each so that both see the same machine at the same time. Both train the rollout stage that
# every trainer since commit 3da6ac3 runs (bench/train-iteration.py's `stage`: 20 free-running steps, 75 % prior
# z, the contact and floor losses, rest starts) with the recipe's learning rate and its decay on the clock of its
# 480-minute plan; B's arguments go to this trainer after it (e.g. a larger batch). Every snapshot of both is then
# scored on one protocol by this checkout's `comet_train.score` (10 steps, z from the prior), and the report says
# how long each took to reach the other's final δ MSE, and at how many transitions per second.
#
# Usage: bench/commit-to-loss.sh DATA OUT MINUTES OTHER_MODELS [B arguments...]
#   OTHER_MODELS: the models/ folder of the other commit, e.g. from
#   `git archive 3da6ac3 models/comet_train | tar -x -C DIR` (then DIR/models)
#   e.g. bench/commit-to-loss.sh DATA OUT 16 DIR/models --batch 1024 --lr 5.66e-4
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 DATA OUT MINUTES OTHER_MODELS [B arguments...]" >&2
  exit 2
fi
data=$(realpath "$1") out=$(realpath -m "$2") minutes=$3 other=$(realpath "$4")
shift 4
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$root/models/.venv/bin/python"
[ -f "$other/comet_train/train.py" ] || { echo "$0: $other holds no comet_train trainer" >&2; exit 2; }
if [ -e "$out/a" ] || [ -e "$out/b" ]; then
  echo "$0: $out already holds a run; give a new folder" >&2
  exit 2
fi
mkdir -p "$out"
printf '%s\n' "A: the other trainer" "B: this trainer${*:+ $*}" > "$out/variants.txt"
plan=(--iters 1000000 -- --max-minutes 480 --stop-minutes "$minutes" --lr 4e-4 --decay-from 0.7 --keep-snapshots
  --log-every 5)
"$py" "$root/bench/train-iteration.py" --data "$data" --recipe stage --out "$out/a" --models "$other" "${plan[@]}" \
  > "$out/a.log" 2>&1 &
"$py" "$root/bench/train-iteration.py" --data "$data" --recipe stage --out "$out/b" "${plan[@]}" "$@" \
  > "$out/b.log" 2>&1 &
wait
for name in a b; do
  (cd "$root/models" && PYTHONPATH=. "$py" -m comet_train.score --data "$data" "$out/$name") > "$out/$name.score.jsonl"
done

PYTHONPATH="$root/models" "$py" - "$out" <<'PY'
import json, sys
from pathlib import Path

from comet_train.score import equal_loss

out = Path(sys.argv[1])
runs = {}
for name in ("a", "b"):
    log = [json.loads(line) for line in open(out / f"{name}.score.jsonl")]
    rates = json.loads((out / f"{name}.log").read_text().strip().splitlines()[-1])["transitions_per_s_median"]
    runs[name] = {"log": log, "transitions_per_s": rates}

variants = (out / "variants.txt").read_text().splitlines()
print("| trainer | transitions/s (median) | δ MSE at the end (common protocol) | 10 free-running steps (cm) | minutes |")
print("|---|---|---|---|---|")
for (name, r), v in zip(runs.items(), variants):
    last = r["log"][-1]
    print(f"| {v} | {r['transitions_per_s']:.0f} | {last['val_rec']:.4f} | {last['val_ar_pos_cm']:.2f} | "
          f"{last['minutes']:.1f} |")
lines, result = equal_loss({name.upper(): r["log"] for name, r in runs.items()})
print("\n".join(lines))
result["transitions_per_s"] = {k: r["transitions_per_s"] for k, r in runs.items()}
print(json.dumps(result))
PY
