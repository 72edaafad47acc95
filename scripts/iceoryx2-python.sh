#!/usr/bin/env bash
# Locate (installing on first use) a Python interpreter with the `iceoryx2`
# PyPI package, for examples/python-ecu/ and its end-to-end test.
#
#   scripts/iceoryx2-python.sh             print the absolute path of that python
#   scripts/iceoryx2-python.sh ARGS...     run `python ARGS...`
#
# The version is pinned to the iceoryx2 crate the rig is built with (0.10):
# processes of different iceoryx2 versions cannot share a service. The venv
# lives in `<repo>/.venv-iceoryx2/` (ignored by git: it holds a `.gitignore`
# with `*`). Installing needs `python3` (>= 3.8) with venv and pip access to
# PyPI; concurrent callers are serialised with flock.
#
# Environment:
#   PYTHON               interpreter used to create the venv (default: python3)
#   ICEORYX2_PY_VENV     venv location (default: <repo>/.venv-iceoryx2)
set -euo pipefail

readonly ICEORYX2_VERSION="0.10.0"

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$script_dir/.." && pwd)"
# shellcheck source=lib/pinned-python.sh
source "$script_dir/lib/pinned-python.sh"
pinned_python iceoryx2-python.sh iceoryx2 "$ICEORYX2_VERSION" iceoryx2 "${ICEORYX2_PY_VENV:-$repo_root/.venv-iceoryx2}" "$@"
