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
venv="${ASAMMDF_PY_VENV:-$repo_root/.venv-asammdf}"
python_bin="$venv/bin/python"
stamp="$venv/.asammdf-version"

is_installed() {
    [[ -x "$python_bin" && -f "$stamp" && "$(cat "$stamp")" == "$ASAMMDF_VERSION" ]]
}

install() {
    local python="${PYTHON:-python3}"
    command -v "$python" >/dev/null 2>&1 || {
        echo "asammdf-python.sh: '$python' not found; install Python 3 (with venv and pip)" >&2
        exit 1
    }
    echo "asammdf-python.sh: installing asammdf==$ASAMMDF_VERSION into $venv ..." >&2
    rm -rf "$venv"
    "$python" -m venv "$venv" >&2
    printf '*\n' >"$venv/.gitignore"
    "$python_bin" -m pip install --disable-pip-version-check --no-input --quiet "asammdf==$ASAMMDF_VERSION" >&2
    "$python_bin" -c "import asammdf" >&2
    printf '%s' "$ASAMMDF_VERSION" >"$stamp"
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
