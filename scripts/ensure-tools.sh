#!/usr/bin/env bash
# Installs what the build and the tests need, once; each step is a no-op when the tool is already there.
# Usage: ensure-tools.sh [wasm] [node] [py]   (no argument: all)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
want=${*:-"wasm node py"}

# Must equal the wasm-bindgen crate version pinned in wasm/Cargo.toml (the CLI refuses a mismatched module).
WASM_BINDGEN_VERSION=0.2.130

if [[ " $want " == *" wasm "* ]]; then
  command -v cargo >/dev/null || { echo "cargo not found: install Rust (rustup) first" >&2; exit 1; }
  if ! rustup target list --installed 2>/dev/null | grep -q wasm32-unknown-unknown; then
    echo "[tools] adding the wasm32-unknown-unknown target"
    rustup target add wasm32-unknown-unknown
  fi
  if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$WASM_BINDGEN_VERSION" ]; then
    # Not --locked: the locked build wants a webpki-roots version the registry no longer serves.
    echo "[tools] installing wasm-bindgen-cli $WASM_BINDGEN_VERSION (takes several minutes, once)"
    cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION"
  fi
fi

if [[ " $want " == *" node "* ]]; then
  if [ ! -d "$root/node_modules" ] || [ "$root/package-lock.json" -nt "$root/node_modules/.package-lock.json" ]; then
    echo "[tools] installing npm packages"
    # onnxruntime-node's postinstall would try to download GPU providers; the CPU build ships inside the package.
    (cd "$root" && ONNXRUNTIME_NODE_INSTALL=skip npm ci --no-audit --no-fund)
  fi
fi

if [[ " $want " == *" py "* ]]; then
  bash "$root/models/setup.sh"
fi
