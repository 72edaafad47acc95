#!/usr/bin/env bash
# Locate (installing on first use) the real `rerun` command-line tool.
#
#   scripts/rerun-cli.sh                 print the absolute path of the `rerun` executable
#   scripts/rerun-cli.sh ARGS...         run `rerun ARGS...` (e.g. `rrd verify trace.rrd`)
#
# Why a Python virtualenv: the `rerun` CLI (`rerun rrd verify|stats|print|...`)
# ships inside the PyPI wheel `rerun-sdk`; building it from crates.io would pull
# the whole viewer. The version is pinned to the `rerun` crate the project
# writes with (0.36.3), because only adjacent minor versions read each other.
#
# The virtualenv lives in `<repo>/.venv-rerun/` and ignores itself for git
# (it contains a `.gitignore` with `*`). Installing needs `python3` (>= 3.9)
# with `venv` and pip access to PyPI; it takes ~1 min once, after that this
# script returns in milliseconds. Concurrent callers (parallel tests) are
# serialised with flock, so the install happens once.
#
# Environment:
#   PYTHON            interpreter used to create the venv (default: python3)
#   RERUN_CLI_VENV    venv location (default: <repo>/.venv-rerun)
#
# Analytics: `CI=1` is exported for every `rerun` run started from here, and
# on install `rerun analytics disable` is run once, which also swallows the
# one-time first-run notice (it is stored in the user's rerun config).
set -euo pipefail

readonly RERUN_SDK_VERSION="0.36.3"

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$script_dir/.." && pwd)"
venv="${RERUN_CLI_VENV:-$repo_root/.venv-rerun}"
rerun_bin="$venv/bin/rerun"
stamp="$venv/.rerun-sdk-version"

export CI="${CI:-1}"

is_installed() {
    [[ -x "$rerun_bin" && -f "$stamp" && "$(cat "$stamp")" == "$RERUN_SDK_VERSION" ]]
}

install() {
    local python="${PYTHON:-python3}"
    command -v "$python" >/dev/null 2>&1 || {
        echo "rerun-cli.sh: '$python' not found; install Python 3 (with venv and pip)" >&2
        exit 1
    }
    echo "rerun-cli.sh: installing rerun-sdk==$RERUN_SDK_VERSION into $venv ..." >&2
    # A half-made venv (no stamp) from an interrupted install is discarded.
    rm -rf "$venv"
    "$python" -m venv "$venv" >&2
    printf '*\n' >"$venv/.gitignore"
    "$venv/bin/python" -m pip install --disable-pip-version-check --no-input --quiet \
        "rerun-sdk==$RERUN_SDK_VERSION" >&2
    [[ -x "$rerun_bin" ]] || {
        echo "rerun-cli.sh: rerun-sdk installed but $rerun_bin is missing" >&2
        exit 1
    }
    # Persistently opt out (and eat the first-run notice) before anyone uses it.
    "$rerun_bin" analytics disable >/dev/null 2>&1 || true
    # Written last: its presence means the install completed.
    printf '%s' "$RERUN_SDK_VERSION" >"$stamp"
    echo "rerun-cli.sh: installed $("$rerun_bin" --version 2>/dev/null | head -n 1)" >&2
}

if ! is_installed; then
    # Serialise concurrent installers on a lock held on this script file itself
    # (an advisory lock needs no write access and leaves no file behind).
    exec 9<"${BASH_SOURCE[0]}"
    flock 9
    is_installed || install
    exec 9<&-
fi

if [[ $# -eq 0 ]]; then
    printf '%s\n' "$rerun_bin"
else
    exec "$rerun_bin" "$@"
fi
