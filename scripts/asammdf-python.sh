#!/usr/bin/env bash
# Locate (installing on first use) a Python interpreter with the `asammdf`
# PyPI package (the reference MDF reader), for the MDF 4 export's test
# (rigs/tests/mdf4.rs) and for looking at an exported `trace.mf4`:
#   scripts/asammdf-python.sh -c "from asammdf import MDF; print(MDF('trace.mf4').info())"
#
#   scripts/asammdf-python.sh             print the absolute path of that python
#   scripts/asammdf-python.sh ARGS...     run `python ARGS...`
#
# The version is pinned so the test reads files the same way everywhere. The
# venv lives in `<repo>/.venv-asammdf/` (ignored by git: it holds a
# `.gitignore` with `*`). The GUI (`asammdf[gui]`) is not installed here. Installing needs `python3` (>= 3.8) with venv and pip access to
# PyPI; concurrent callers are serialised with flock.
#
# Environment:
#   PYTHON               interpreter used to create the venv (default: python3)
#   ASAMMDF_PY_VENV     venv location (default: <repo>/.venv-asammdf)
set -euo pipefail

readonly ASAMMDF_VERSION="8.8.28"

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$script_dir/.." && pwd)"
# shellcheck source=lib/pinned-python.sh
source "$script_dir/lib/pinned-python.sh"
pinned_python asammdf-python.sh asammdf "$ASAMMDF_VERSION" asammdf "${ASAMMDF_PY_VENV:-$repo_root/.venv-asammdf}" "$@"
