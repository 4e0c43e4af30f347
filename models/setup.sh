#!/usr/bin/env bash
# Creates models/.venv with the pinned training stack. Idempotent: a second run only checks the pins.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv"
req="$here/requirements.txt"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
# Compare installed versions with the pins without touching the network; install only what differs.
missing="$("$venv/bin/python" - "$req" <<'PY'
import sys
from importlib import metadata
for line in open(sys.argv[1]):
    line = line.split("#")[0].strip()
    if not line:
        continue
    name, version = line.split("==")
    try:
        if metadata.version(name) != version:
            print(line)
    except metadata.PackageNotFoundError:
        print(line)
PY
)"
if [ -n "$missing" ]; then
  # torch with its CUDA libraries is most of the 5 GB. One package per pip call and no wheel cache, so the disk
  # holds the venv plus one wheel at a time (pip would otherwise keep all 2.7 GB of wheels until the end).
  free_kib=$(df -Pk "$here" | awk 'NR == 2 {print $4}')
  if [[ "$missing" == *torch==* ]] && [ "$free_kib" -lt $((6 * 1024 * 1024)) ]; then
    echo "models/.venv needs about 6 GB of free disk for torch and its CUDA libraries; $((free_kib / 1024)) MB free" >&2
    exit 1
  fi
  echo "installing: $(echo $missing | tr '\n' ' ')"
  "$venv/bin/python" -m pip install --quiet --no-cache-dir --upgrade pip
  for pin in $missing; do
    "$venv/bin/python" -m pip install --quiet --no-cache-dir --no-deps "$pin"
  done
else
  echo "models/.venv is up to date"
fi
