#!/usr/bin/env bash
# Locate (installing on first use) a Python interpreter with the `fmpy` PyPI
# package (an FMI importer and validator no one here wrote), for the FMU
# export's tests (plant-rt/fmu/tests/) and for checking an exported FMU:
#   scripts/fmpy-python.sh -m fmpy.command_line validate driveline.fmu
#
#   scripts/fmpy-python.sh             print the absolute path of that python
#   scripts/fmpy-python.sh ARGS...     run `python ARGS...`
#
# The version is pinned so the tests validate and simulate the same way
# everywhere. The venv lives in `<repo>/.venv-fmpy/` (ignored by git: it holds
# a `.gitignore` with `*`). Installing needs `python3` (>= 3.8) with venv and
# pip access to PyPI; concurrent callers are serialised with flock.
#
# Environment:
#   PYTHON            interpreter used to create the venv (default: python3)
#   FMPY_PY_VENV      venv location (default: <repo>/.venv-fmpy)
set -euo pipefail

readonly FMPY_VERSION="0.3.32"

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$script_dir/.." && pwd)"
# shellcheck source=lib/pinned-python.sh
source "$script_dir/lib/pinned-python.sh"
pinned_python fmpy-python.sh fmpy "$FMPY_VERSION" fmpy "${FMPY_PY_VENV:-$repo_root/.venv-fmpy}" "$@"
