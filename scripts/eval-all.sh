#!/usr/bin/env bash
# Runs every evaluation protocol of supplementary D at full size, then the RGF K ablation (Table 2), the
# protocols through the finishing pass (1 trial), the naturalness report and its variants, and the style report
# and its variants, and writes each report as JSON and Markdown into docs/ (docs/eval/, docs/results-*.md).
#
# Needs the trained model (models/comet.onnx + models/comet.json) and the prepared dataset
# (COMET_DATA_DIR, or --data DIR as the first two arguments); the style reports need the unpacked mocap
# (COMET_MOCAP_DIR or scripts/mocap-dir.sh) and are skipped without it. Extra arguments go to every protocol's
# `comet eval`.
# Environment: THREADS (default: all cores), SKIP_ABLATION=1 to skip the K sweep,
# GMM_CACHE (folder for fitted GMMs, default: the system's temporary folder).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
if [ "${1:-}" = "--data" ]; then export COMET_DATA_DIR="$2"; shift 2; fi
if [ -z "${COMET_DATA_DIR:-}" ] || [ ! -f "$COMET_DATA_DIR/clips.json" ]; then
  echo "eval-all: set COMET_DATA_DIR to a 'comet prep' output folder (or pass --data DIR)" >&2
  exit 1
fi
for f in models/comet.onnx models/comet.json; do
  [ -f "$f" ] || { echo "eval-all: $f is missing (train and export the model first)" >&2; exit 1; }
done
(cd wasm && cargo build --release --bin comet)
comet="$root/wasm/target/release/comet"
threads=(); [ -n "${THREADS:-}" ] && threads=(--threads "$THREADS")
cache=(); [ -n "${GMM_CACHE:-}" ] && cache=(--gmm-cache "$GMM_CACHE")
mkdir -p docs/eval

for protocol in single-joint multi-joint sequential inbetween; do
  echo "== $protocol" >&2
  "$comet" eval --protocol "$protocol" --model models/comet.onnx "${threads[@]}" "${cache[@]}" "$@" \
    -o "docs/eval/$protocol.json" --markdown "docs/results-$protocol.md"
done

if [ "${SKIP_ABLATION:-0}" != "1" ]; then
  reports=()
  for k in 0 3 5 10 30 50 100; do
    echo "== single-joint, K = $k" >&2
    if [ "$k" = 0 ]; then rgf=(--rgf off); else rgf=(--k "$k"); fi
    "$comet" eval --protocol single-joint --model models/comet.onnx "${rgf[@]}" "${threads[@]}" "${cache[@]}" "$@" \
      -o "docs/eval/single-joint-k$k.json"
    reports+=("docs/eval/single-joint-k$k.json")
  done
  "$comet" eval --render "${reports[@]}" --markdown docs/results-k-ablation.md
fi

mkdir -p docs/eval/finished
for protocol in single-joint multi-joint sequential inbetween; do
  echo "== $protocol, with the finishing pass" >&2
  "$comet" eval --protocol "$protocol" --model models/comet.onnx --finish --trials 1 "${threads[@]}" "${cache[@]}" "$@" \
    -o "docs/eval/finished/$protocol.json" --markdown "docs/eval/finished/$protocol.md"
done

# The protocols with intention guidance at 7 / 0.5 (models/README.md, "Intention guidance and intention gain"),
# 1 trial: a subset of the full runs' cases (case seeds depend only on the case).
mkdir -p docs/eval/guided
for protocol in single-joint multi-joint sequential inbetween; do
  echo "== $protocol, guided" >&2
  "$comet" eval --protocol "$protocol" --model models/comet.onnx --guidance 7 --pose-guidance 0.5 --trials 1 \
    "${threads[@]}" "${cache[@]}" "$@" -o "docs/eval/guided/$protocol.json"
done

# The naturalness report at the page's settings, then the model in other settings (the model alone).
mkdir -p docs/eval/naturalness
natural() { "$comet" eval --protocol naturalness --data "$COMET_DATA_DIR" --trials 10 "${threads[@]}" "$@"; }
echo "== naturalness" >&2
natural -o docs/eval/naturalness.json --markdown docs/eval/naturalness.md
natural --no-finish --rgf off -o docs/eval/naturalness/rgf-off.json
natural --no-finish --alpha 0.1 -o docs/eval/naturalness/alpha-0.1.json
natural --no-finish --guidance 7 --pose-guidance 0.5 -o docs/eval/naturalness/guided.json
natural --no-finish --onset-guidance 3 --onset-pose-guidance 0.5 -o docs/eval/naturalness/onset.json
natural --no-finish --intention-gain 1 -o docs/eval/naturalness/paper-gain.json
natural --no-finish --latent-scale 0 -o docs/eval/naturalness/z0.json
natural --feed-finished-back -o docs/eval/naturalness/finished-fed-back.json --markdown docs/eval/naturalness/finished-fed-back.md

mocap=${COMET_MOCAP_DIR:-$(scripts/mocap-dir.sh)}
styles="$mocap/styles/bandai-namco-1/dataset/Bandai-Namco-Research-Motiondataset-1"
if [ -d "$styles" ]; then
  style() { name=$1; shift; "$comet" eval --protocol style --data "$styles" "${threads[@]}" "$@" \
    -o "docs/eval/$name.json" --markdown "docs/eval/$name.md"; }
  echo "== style" >&2
  style style --trials 8
  style style-seed-2 --trials 8 --seed 2
  style style-no-cadence --trials 8 --style-cadence off
  style style-legs-from-style --trials 8 --style-walk-legs off
  style style-pull-only --trials 8 --style-offsets off --style-cadence off --style-walk-legs off
  style style-no-finish --trials 8 --no-finish
  style style-all-channels --trials 8 --adapt-assign all
  style style-diagonal --trials 4 --style-fit diagonal
  style style-short-clip --trials 4 --style-fit short-clip
  style style-d-goal --trials 4 --style-everywhere off
  style style-paper-alpha --trials 8 --style-alpha 0.01
else
  echo "eval-all: no Bandai-Namco dataset-1 styles under $mocap: style reports skipped" >&2
fi
echo "eval-all: reports in docs/eval/, Markdown in docs/results-*.md" >&2
