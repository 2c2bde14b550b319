#!/usr/bin/env bash
# Create .venv (if absent) and install the pinned dependencies and this package into it.
# Sourced by scripts/demo and scripts/test; safe to run again (it only adds what is missing).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${SOFTARM_VENV:-$repo/.venv}"
stamp="$venv/.softarm-requirements"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! cmp -s "$repo/requirements.txt" "$stamp" 2>/dev/null; then
  "$venv/bin/python" -m pip install --quiet --upgrade "pip==25.3" "setuptools==80.9.0" "wheel==0.45.1"
  "$venv/bin/python" -m pip install --quiet -r "$repo/requirements.txt"
  cp "$repo/requirements.txt" "$stamp"
fi
"$venv/bin/python" -m pip install --quiet --no-deps --no-build-isolation -e "$repo"
export PATH="$venv/bin:$PATH"
