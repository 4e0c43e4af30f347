#!/usr/bin/env bash
# Every test tier: Rust unit + integration tests, Node tests on the built WASM, Python trainer tests, and the
# browser end-to-end tests (headless Chromium, WebGPU and WebGL2).
# Usage: test.sh [rust|node|py|e2e]...  (no argument: all). Installs missing tools first.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
tiers=${*:-"rust node py e2e"}
status=0

mocap=$(bash "$root/scripts/mocap-dir.sh" || true)
if [ -n "$mocap" ]; then
  export COMET_MOCAP_DIR="$mocap"
  echo "[test] real mocap: found"
else
  echo "[test] real mocap absent (../shared/mocap): tests that need it will say they skip"
fi

if [[ " $tiers " == *" rust "* ]]; then
  echo "[test] Rust unit and integration tests"
  (cd "$root/wasm" && cargo test --release) || status=1
fi

if [[ " $tiers " == *" node "* ]]; then
  echo "[test] Node tests on the WASM build"
  bash "$root/scripts/ensure-tools.sh" node
  bash "$root/scripts/build-wasm.sh" node && (cd "$root" && node --test tests/node/) || status=1
fi

if [[ " $tiers " == *" py "* ]]; then
  if [ -f "$root/models/setup.sh" ]; then
    echo "[test] Python trainer tests"
    bash "$root/scripts/ensure-tools.sh" py
    (cd "$root/models" && .venv/bin/python -m pytest -q tests) || status=1
  fi
fi

if [[ " $tiers " == *" e2e "* ]]; then
  echo "[test] browser end-to-end tests (Chromium: WebGPU, then WebGL2 only)"
  if [ ! -x /usr/bin/chromium ]; then
    echo "[test] installing Debian's chromium"
    sudo=$([ "$(id -u)" = 0 ] || echo sudo)
    $sudo apt-get install -y chromium >/dev/null 2>&1 || { $sudo apt-get update >/dev/null 2>&1 && $sudo apt-get install -y chromium >/dev/null 2>&1; } || true
  fi
  if [ ! -x /usr/bin/chromium ]; then
    echo "[test] skipping e2e: /usr/bin/chromium is missing and 'apt-get install -y chromium' failed"
  elif [ ! -f "$root/models/comet.onnx" ] && [ -z "${COMET_MODEL_DIR:-}" ]; then
    echo "[test] skipping e2e: no model in models/ (comet.onnx); set COMET_MODEL_DIR to an exported model folder"
  else
    bash "$root/scripts/ensure-tools.sh" node
    bash "$root/scripts/build-wasm.sh" web && (cd "$root" && node --test --test-concurrency=1 e2e/) || status=1
  fi
fi

exit $status
