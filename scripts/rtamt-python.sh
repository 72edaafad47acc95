#!/usr/bin/env bash
# Locate (installing on first use) a Python interpreter with the `rtamt` PyPI
# package (an STL monitor no one here wrote), for tests/tests/rtamt_margins.rs
# and for checking margins by hand:
#   scripts/rtamt-python.sh scripts/stl/rtamt_margins.py RUN_DIR SCENARIO.toml
#
#   scripts/rtamt-python.sh             print the absolute path of that python
#   scripts/rtamt-python.sh ARGS...     run `python ARGS...`
#
# Pinned, in its own venv (`<repo>/.venv-rtamt/`, ignored by git): rtamt
# 0.4.10 pins antlr4-python3-runtime 4.7, which must not replace another
# tool's. Needs python3 >= 3.11 (the script reads TOML with tomllib).
#
# Environment:
#   PYTHON            interpreter used to create the venv (default: python3)
#   RTAMT_PY_VENV     venv location (default: <repo>/.venv-rtamt)
set -euo pipefail

readonly RTAMT_VERSION="0.4.10"

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$script_dir/.." && pwd)"
# shellcheck source=lib/pinned-python.sh
source "$script_dir/lib/pinned-python.sh"
pinned_python rtamt-python.sh rtamt "$RTAMT_VERSION" rtamt "${RTAMT_PY_VENV:-$repo_root/.venv-rtamt}" "$@"
