#!/usr/bin/env bash
# Builds the core for the browser (web/pkg, ES module) and for Node tests (pkg/node, CommonJS).
# Usage: build-wasm.sh [web|node|all] [--debug]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
target=${1:-all}
profile=wasm-release
[ "${2:-}" = "--debug" ] && profile=dev
bash "$root/scripts/ensure-tools.sh" wasm
cd "$root/wasm"
cargo build --lib --target wasm32-unknown-unknown --no-default-features --profile "$profile"
dir=$([ "$profile" = dev ] && echo debug || echo "$profile")
module="$root/wasm/target/wasm32-unknown-unknown/$dir/comet.wasm"
if [ "$target" = web ] || [ "$target" = all ]; then
  wasm-bindgen --target web --out-dir "$root/web/pkg" "$module"
  # The app fetches the model from /models/ (web/public/models, not committed). COMET_MODEL_DIR overrides the
  # source folder (e.g. a training run's export); keyframes.json always exists in models/.
  models=${COMET_MODEL_DIR:-$root/models}
  mkdir -p "$root/web/public/models"
  for f in comet.onnx comet.json rgf-walk-gmm.json keyframes.json; do
    if [ -f "$models/$f" ]; then cp "$models/$f" "$root/web/public/models/$f"
    elif [ -f "$root/models/$f" ]; then cp "$root/models/$f" "$root/web/public/models/$f"
    else rm -f "$root/web/public/models/$f"; echo "[wasm] note: $f not found: the app will say the model is missing"
    fi
  done
fi
if [ "$target" = node ] || [ "$target" = all ]; then
  wasm-bindgen --target nodejs --out-dir "$root/pkg/node" "$module"
  # The root package is an ES module; the nodejs target is CommonJS.
  echo '{"type": "commonjs"}' > "$root/pkg/node/package.json"
fi
echo "[wasm] $(du -h "$module" | cut -f1) raw, $(gzip -9c "$module" | wc -c | awk '{printf "%.0f KB", $1/1024}') gzipped"
