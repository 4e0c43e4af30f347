#!/usr/bin/env bash
# Builds the WASM core and serves the demo on http://127.0.0.1:5173 (WebGPU needs a secure context: localhost).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/scripts/ensure-tools.sh" wasm node
bash "$root/scripts/build-wasm.sh" web
cd "$root" && exec npx vite web --host 127.0.0.1 --port "${PORT:-5173}" --strictPort
