# Sourced by the scripts/*-python.sh wrappers: a Python venv holding one
# pinned PyPI package, installed on first use (serialised with flock), then
# either its interpreter's path printed or `python ARGS...` run.
#
#   pinned_python TOOL PACKAGE VERSION MODULE VENV [ARGS...]
#
# TOOL names the calling script in messages; MODULE is imported once after
# installing as a check; VENV holds a `.gitignore` with `*` and a version
# stamp, so a changed pin reinstalls. Installing needs `python3` (>= 3.8,
# or $PYTHON) with venv and pip access to PyPI.
pinned_python() {
    local tool="$1" package="$2" version="$3" module="$4" venv="$5"
    shift 5
    local python_bin="$venv/bin/python"
    local stamp="$venv/.$package-version"

    is_installed() {
        [[ -x "$python_bin" && -f "$stamp" && "$(cat "$stamp")" == "$version" ]]
    }

    install() {
        local python="${PYTHON:-python3}"
        command -v "$python" >/dev/null 2>&1 || {
            echo "$tool: '$python' not found; install Python 3 (with venv and pip)" >&2
            exit 1
        }
        echo "$tool: installing $package==$version into $venv ..." >&2
        rm -rf "$venv"
        "$python" -m venv "$venv" >&2
        printf '*\n' >"$venv/.gitignore"
        "$python_bin" -m pip install --disable-pip-version-check --no-input --quiet "$package==$version" >&2
        "$python_bin" -c "import $module" >&2
        printf '%s' "$version" >"$stamp"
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
}
