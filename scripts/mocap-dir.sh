#!/usr/bin/env bash
# Prints the folder holding the unpacked real mocap, unpacking ../shared/mocap once if needed.
# Prints nothing (exit 0) when no mocap is available: tests that need it then skip with a message.
# The data never enters the repo: it is unpacked to a scratch folder outside it.
set -euo pipefail
if [ -n "${COMET_MOCAP_DIR:-}" ] && [ -d "$COMET_MOCAP_DIR" ]; then echo "$COMET_MOCAP_DIR"; exit 0; fi
root=$(cd "$(dirname "$0")/.." && pwd)
archives="$root/../shared/mocap"
ls "$archives"/*.tar.xz >/dev/null 2>&1 || exit 0
dest="${TMPDIR:-/tmp}/comet-mocap"
if [ ! -f "$dest/.unpacked" ]; then
  mkdir -p "$dest"
  for a in "$archives"/*.tar.xz; do tar xJf "$a" -C "$dest"; done
  touch "$dest/.unpacked"
fi
echo "$dest"
