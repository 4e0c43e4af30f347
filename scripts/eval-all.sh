#!/usr/bin/env bash
# Runs every evaluation protocol of supplementary D at full size, then the RGF K ablation (Table 2), and
# writes each report as JSON and Markdown into docs/ (docs/eval/*.json, docs/results-*.md).
#
# Needs the trained model (models/comet.onnx + models/comet.json) and the prepared dataset
# (COMET_DATA_DIR, or --data DIR as the first two arguments). Extra arguments go to every `comet eval`.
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
echo "eval-all: reports in docs/eval/, Markdown in docs/results-*.md" >&2
