#!/usr/bin/env bash
# Every test tier: Rust unit + integration tests, Node tests on the built WASM, Python trainer tests.
# Usage: test.sh [rust|node|py]...  (no argument: all). Installs missing tools first.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
tiers=${*:-"rust node py"}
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

exit $status
