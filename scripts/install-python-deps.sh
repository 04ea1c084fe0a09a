#!/usr/bin/env bash
# Install the project (editable) and its pinned Python dependencies, extra "dev" included,
# into the virtual environment VENV (default .venv), which must exist.
#
# uv first: it downloads, unpacks and byte-compiles in parallel. A fresh venv took
# 3 min 36 s with it (uv's own install included, an empty uv cache) against 4 min 7 s and
# 5 min 32 s with pip, on a two-core host. Byte-compiling stays on: with PYTHONDONTWRITEBYTECODE set,
# an uncompiled venv doubled every stage's import of torch, dask and MuJoCo (14 s, not 7).
# pip is the fallback wherever uv cannot be installed or cannot resolve (a machine that
# reaches only the package indexes of pip's own configuration, which uv does not read).
set -euo pipefail

venv="${1:-.venv}"
python="$venv/bin/python"
if [ ! -x "$python" ]; then
  echo "error: no virtual environment at $venv (create it with: python3 -m venv $venv)" >&2
  exit 1
fi
cd "$(dirname "$0")/.."

if "$python" -m pip install -q --disable-pip-version-check uv \
   && "$venv/bin/uv" pip install -q --python "$python" --compile-bytecode -e ".[dev]"; then
  exit 0
fi
echo "uv could not install the project; installing it with pip instead" >&2
"$python" -m pip install -q --disable-pip-version-check --upgrade pip
"$python" -m pip install -q --disable-pip-version-check -e ".[dev]"
