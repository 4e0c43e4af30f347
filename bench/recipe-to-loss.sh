#!/usr/bin/env bash
# Training speed at equal validation loss between two variants of the one recipe (models/train-default.sh), from
# scratch, side by side on one core each so that both see the same machine at the same time: how long each took
# to reach the other's final validation δ MSE (the same validation subset and protocol for both), and at how
# many transitions per second.
#
# Usage: bench/recipe-to-loss.sh DATA OUT MINUTES [A arguments...] -- [B arguments...]
#   e.g. bench/recipe-to-loss.sh DATA OUT 16 --steps-from 30 --   (A: 30-step rollouts from the start; B: the recipe)
# DATA: a `comet prep --onset-stop` folder. The arguments are appended to the recipe's, so they override it.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 DATA OUT MINUTES [A arguments...] -- [B arguments...]" >&2
  exit 2
fi
data=$(realpath "$1") out=$(realpath -m "$2") minutes=$3
shift 3
a=() b=() side=a
for arg in "$@"; do
  if [ "$arg" = "--" ] && [ $side = a ]; then side=b; continue; fi
  if [ $side = a ]; then a+=("$arg"); else b+=("$arg"); fi
done
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$root/models/.venv/bin/python"
if [ -e "$out/a" ] || [ -e "$out/b" ]; then
  echo "$0: $out already holds a run; give a new folder" >&2
  exit 2
fi
mkdir -p "$out"
printf '%s\n' "A: ${a[*]:-(the recipe)}" "B: ${b[*]:-(the recipe)}" > "$out/variants.txt"
# One process of one thread each; their compact states go beside the runs, not into models/train-run/.
COMET_PROCS=1 COMET_TRAIN_STATE="$out/a-state" "$root/models/train-default.sh" "$data" "$out/a" "$minutes" \
  --threads 1 "${a[@]}" > "$out/a.log" 2>&1 &
COMET_PROCS=1 COMET_TRAIN_STATE="$out/b-state" "$root/models/train-default.sh" "$data" "$out/b" "$minutes" \
  --threads 1 "${b[@]}" > "$out/b.log" 2>&1 &
wait

PYTHONPATH="$root/models" "$py" - "$out" <<'PY'
import json, re, statistics, sys
from pathlib import Path

from comet_train.score import equal_loss

out = Path(sys.argv[1])
runs = {}
for name in ("a", "b"):
    log = [json.loads(line) for line in open(out / name / "log.jsonl")]
    text = (out / f"{name}.log").read_text()
    rates = [float(r) for r in re.findall(r"transitions/s (\d+)", text)][1:]
    runs[name] = {"log": log, "transitions_per_s": statistics.median(rates), "iterations": log[-1]["iter"]}

variants = (out / "variants.txt").read_text().splitlines()
print("| variant | transitions/s (median) | iterations | validation δ MSE at the end | free-running error (cm) | minutes |")
print("|---|---|---|---|---|---|")
for (name, r), v in zip(runs.items(), variants):
    last = r["log"][-1]
    print(f"| {v} | {r['transitions_per_s']:.0f} | {r['iterations']} | {last['val_rec']:.4f} | "
          f"{last['val_ar_pos_cm']:.2f} | {last['minutes']:.1f} |")
lines, result = equal_loss({name.upper(): r["log"] for name, r in runs.items()})
print("\n".join(lines))
result["transitions_per_s"] = {k: r["transitions_per_s"] for k, r in runs.items()}
print(json.dumps(result))
PY
