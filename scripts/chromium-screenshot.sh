#!/usr/bin/env bash
# A screenshot of a page in headless Chromium (Debian's package), offline.
#
#   scripts/chromium-screenshot.sh URL OUT.png [WIDTHxHEIGHT] [MAX_S]
#
# Renders with the software rasterizer (SwiftShader: WebGL without a GPU,
# what the Rerun web viewer needs), driven over the DevTools protocol on a
# pipe (scripts/lib/chromium_cdp.py): a screenshot every second of real time
# until two in a row are the same (loaded and drawn), at most MAX_S seconds
# (default 90). Nothing leaves the machine: every request that is not to
# loopback goes to a proxy that is not there (127.0.0.1:9), and the tests run
# it inside a network namespace that has only loopback. Chromium is installed
# with apt-get when missing (root). Exit 0 with OUT.png written; 1 otherwise.
set -euo pipefail

if [[ $# -lt 2 ]]; then
    echo "usage: $0 URL OUT.png [WIDTHxHEIGHT] [MAX_S]" >&2
    exit 2
fi
url="$1"
out="$(realpath -m "$2")"
size="${3:-1600x1000}"
max_s="${4:-90}"

if ! command -v chromium >/dev/null 2>&1; then
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) >&2 ||
            { echo "chromium-screenshot.sh: could not install chromium" >&2; exit 1; }
    else
        echo "chromium-screenshot.sh: no chromium; apt-get install chromium" >&2
        exit 1
    fi
fi

profile="$(mktemp -d /tmp/chromium-screenshot-XXXXXX)"
trap 'rm -rf "$profile"' EXIT
rm -f "$out"
script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
python3 "$script_dir/lib/chromium_cdp.py" "$(command -v chromium)" "$url" "$out" "$size" "$max_s" "$profile"
