#!/usr/bin/env bash
# A screenshot of a page in headless Chromium (Debian's package), offline.
#
#   scripts/chromium-screenshot.sh URL OUT.png [WIDTHxHEIGHT] [WAIT_MS]
#
# Renders with the software rasterizer (SwiftShader: WebGL without a GPU,
# what the Rerun web viewer needs) and takes the screenshot after WAIT_MS of
# page time (default 30000: the web viewer loads its wasm, then the
# recording). Nothing leaves the machine: every request that is not to
# loopback goes to a proxy that is not there (127.0.0.1:9), and the tests run
# it inside a network namespace that has only loopback. Chromium is installed
# with apt-get when missing (root). Exit 0 with OUT.png written; 1 otherwise.
set -euo pipefail

if [[ $# -lt 2 ]]; then
    echo "usage: $0 URL OUT.png [WIDTHxHEIGHT] [WAIT_MS]" >&2
    exit 2
fi
url="$1"
out="$(realpath -m "$2")"
size="${3:-1600x1000}"
wait_ms="${4:-30000}"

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
# --virtual-time-budget: the screenshot is taken once the page has had
# WAIT_MS of (virtual) time; the hard timeout guards against a hung browser.
timeout 180 chromium --headless=new --no-sandbox \
    --use-angle=swiftshader --enable-unsafe-swiftshader \
    --window-size="${size/x/,}" --hide-scrollbars \
    --user-data-dir="$profile" --no-first-run --no-default-browser-check \
    --disable-background-networking --disable-component-update --disable-sync \
    --disable-default-apps --disable-breakpad --metrics-recording-only \
    --proxy-server=http://127.0.0.1:9 \
    --virtual-time-budget="$wait_ms" \
    --screenshot="$out" "$url" >"$profile/chromium.log" 2>&1 || true
if [[ ! -s "$out" ]]; then
    echo "chromium-screenshot.sh: no screenshot of $url; chromium's log:" >&2
    tail -20 "$profile/chromium.log" >&2
    exit 1
fi
echo "chromium-screenshot.sh: $out ($size)" >&2
