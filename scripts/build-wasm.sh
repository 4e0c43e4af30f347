#!/usr/bin/env bash
# Builds the core for the browser (web/pkg, ES module) and for Node tests (pkg/node, CommonJS), each as a simd128
# module and a relaxed-SIMD one (pkg/node-relaxed for Node).
# Usage: build-wasm.sh [web|node|all] [--debug]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
target=${1:-all}
profile=wasm-release
[ "${2:-}" = "--debug" ] && profile=dev
bash "$root/scripts/ensure-tools.sh" wasm
cd "$root/wasm"
cargo build --lib --target wasm32-unknown-unknown --no-default-features --profile "$profile"
# The same module with relaxed SIMD's fused multiply-add in the dense kernels (nn/simd128.rs), loaded where the
# engine validates it (web/src/relaxed-simd.js); its own target folder, since the flags differ.
RUSTFLAGS="-C target-feature=+simd128,+relaxed-simd" CARGO_TARGET_DIR="$root/wasm/target/relaxed" \
  cargo build --lib --target wasm32-unknown-unknown --no-default-features --profile "$profile"
dir=$([ "$profile" = dev ] && echo debug || echo "$profile")
module="$root/wasm/target/wasm32-unknown-unknown/$dir/comet.wasm"
relaxed="$root/wasm/target/relaxed/wasm32-unknown-unknown/$dir/comet.wasm"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
strip=()
[ "$profile" = dev ] || strip=(--remove-name-section --remove-producers-section)
# Binds `$2` into `$3` for wasm-bindgen target `$1` (more wasm-bindgen flags after), then adds the relaxed
# build's module beside it as comet_relaxed_bg.wasm. One glue serves both: the build refuses if the two modules'
# bindings differ.
bind() {
  wasm-bindgen --target "$1" --out-dir "$3" "${@:4}" "$2"
  wasm-bindgen --target "$1" --out-dir "$scratch/$1" "${@:4}" "$relaxed"
  if ! cmp -s "$3/comet.js" "$scratch/$1/comet.js"; then
    echo "[wasm] the simd128 and relaxed-SIMD builds have different bindings ($1)" >&2
    exit 1
  fi
  cp "$scratch/$1/comet_bg.wasm" "$3/comet_relaxed_bg.wasm"
}
if [ "$target" = web ] || [ "$target" = all ]; then
  # The page's modules leave out the function names (a fifth of the download; docs/benchmarks.md, "WASM size"):
  # a panic's stack then shows function indices. `--debug` keeps them; the Node builds keep them for the tests.
  bind web "$module" "$root/web/pkg" "${strip[@]}"
  # The app fetches the model from models/ beside the page (web/public/models, not committed). COMET_MODEL_DIR overrides the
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
  bind nodejs "$module" "$root/pkg/node"
  # The nodejs glue reads comet_bg.wasm beside itself: the relaxed build gets a folder of its own.
  mkdir -p "$root/pkg/node-relaxed"
  cp "$root/pkg/node/comet.js" "$root/pkg/node/comet.d.ts" "$root/pkg/node-relaxed/"
  cp "$root/pkg/node/comet_relaxed_bg.wasm" "$root/pkg/node-relaxed/comet_bg.wasm"
  # The root package is an ES module; the nodejs target is CommonJS.
  echo '{"type": "commonjs"}' > "$root/pkg/node/package.json"
  echo '{"type": "commonjs"}' > "$root/pkg/node-relaxed/package.json"
fi
size() { echo "[wasm] $1: $(du -h "$2" | cut -f1) raw, $(gzip -9c "$2" | wc -c | awk '{printf "%.0f KiB", $1/1024}') gzipped"; }
size "simd128 (as linked)" "$module"
size "relaxed-SIMD (as linked)" "$relaxed"
if [ "$target" = web ] || [ "$target" = all ]; then
  size "simd128 (the page's)" "$root/web/pkg/comet_bg.wasm"
  size "relaxed-SIMD (the page's)" "$root/web/pkg/comet_relaxed_bg.wasm"
fi
