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
venv="${ICEORYX2_PY_VENV:-$repo_root/.venv-iceoryx2}"
python_bin="$venv/bin/python"
stamp="$venv/.iceoryx2-version"

is_installed() {
    [[ -x "$python_bin" && -f "$stamp" && "$(cat "$stamp")" == "$ICEORYX2_VERSION" ]]
}

install() {
    local python="${PYTHON:-python3}"
    command -v "$python" >/dev/null 2>&1 || {
        echo "iceoryx2-python.sh: '$python' not found; install Python 3 (with venv and pip)" >&2
        exit 1
    }
    echo "iceoryx2-python.sh: installing iceoryx2==$ICEORYX2_VERSION into $venv ..." >&2
    rm -rf "$venv"
    "$python" -m venv "$venv" >&2
    printf '*\n' >"$venv/.gitignore"
    "$python_bin" -m pip install --disable-pip-version-check --no-input --quiet "iceoryx2==$ICEORYX2_VERSION" >&2
    "$python_bin" -c "import iceoryx2" >&2
    printf '%s' "$ICEORYX2_VERSION" >"$stamp"
}

if ! is_installed; then
    exec 9<"${BASH_SOURCE[0]}"
    flock 9
    is_installed || install
    exec 9<&-
fi

if [[ $# -eq 0 ]]; then
    printf '%s\n' "$python_bin"
else
    exec "$python_bin" "$@"
fi
