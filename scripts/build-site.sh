#!/usr/bin/env bash
# Builds the static site: web/dist holds the page, both builds of the WASM core (simd128 and relaxed SIMD), the
# model files and the character, every URL relative to the page. Publish the folder as it is (README.md).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/scripts/ensure-tools.sh" wasm node
bash "$root/scripts/build-wasm.sh" web
cd "$root" && npx vite build web
missing=0
for f in index.html favicon.svg character.glb models/comet.onnx models/comet.json models/keyframes.json models/rgf-walk-gmm.json; do
  [ -f "$root/web/dist/$f" ] || { echo "[site] web/dist/$f is missing" >&2; missing=1; }
done
wasm=$(ls "$root"/web/dist/assets/*.wasm 2>/dev/null | wc -l)
[ "$wasm" -eq 2 ] || { echo "[site] expected the two WASM builds in web/dist/assets, found $wasm" >&2; missing=1; }
[ "$missing" = 0 ] || exit 1
echo "[site] web/dist: $(du -sh "$root/web/dist" | cut -f1); serve it with \`npm run preview\`"
