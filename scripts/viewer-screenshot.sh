#!/usr/bin/env bash
# A screenshot of the real Rerun viewer (0.36.3) showing a recording, as a
# person opening it sees it once it has loaded.
#
#   scripts/viewer-screenshot.sh RECORDING.rrd OUT.png [WIDTHxHEIGHT]
#
# Runs `rerun --headless RECORDING.rrd` (the viewer app in an offscreen
# harness; no display or Xvfb needed) and saves the screenshot once two taken
# a second apart are the same (loaded, blueprint applied), at most after 40 s
# (scripts/lib/viewer_screenshot.py). `rerun --screenshot-to` is not used: it
# captures after ten frames, before the viewer has read a blueprint written at
# the end of the file, where `trace.rrd` carries its final layout.
#
# Needs the Debian package mesa-vulkan-drivers (a software Vulkan driver; it
# is installed here when missing and apt-get can) and the pinned `rerun` CLI
# and its Python SDK from scripts/rerun-cli.sh (installed on first use).
# Takes about 10 s. Exit 0 with OUT.png written; 1 with the reason on stderr.
set -euo pipefail

if [[ $# -lt 2 ]]; then
    echo "usage: $0 RECORDING.rrd OUT.png [WIDTHxHEIGHT]" >&2
    exit 2
fi
[[ -f "$1" ]] || { echo "viewer-screenshot.sh: $1: no such file" >&2; exit 2; }
rrd="$(realpath "$1")"
out="$(realpath -m "$2")"
size="${3:-1600x1000}"

if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers) >&2 ||
            echo "viewer-screenshot.sh: could not install mesa-vulkan-drivers" >&2
    else
        echo "viewer-screenshot.sh: no software Vulkan driver; apt-get install mesa-vulkan-drivers" >&2
        exit 1
    fi
fi

script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
rerun_bin="$("$script_dir/rerun-cli.sh")"
python_bin="$(dirname "$rerun_bin")/python"
exec "$python_bin" "$script_dir/lib/viewer_screenshot.py" "$rerun_bin" "$rrd" "$out" "$size"
