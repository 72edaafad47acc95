#!/usr/bin/env bash
# The real Rerun viewer (0.36.3) opening a long recording with a memory
# limit, its peak memory measured (PERFORMANCE.md, "Reading the hour back"):
#
#   scripts/viewer-memory.sh RECORDING.rrd LIMIT OUT.png
#
# LIMIT is the viewer's own --memory-limit (e.g. 2GB): past it, Rerun drops
# the oldest data it holds. Runs scripts/viewer-screenshot.sh with it and
# samples the resident memory of every `rerun` process once a second until
# the screenshot is taken; prints the peak (the real viewer binary's RSS,
# the Python wrapper's beside it) and keeps OUT.png.
set -euo pipefail
if [[ $# -lt 3 ]]; then
    echo "usage: $0 RECORDING.rrd LIMIT OUT.png" >&2
    exit 2
fi
script_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
peak="$(mktemp)"
echo 0 >"$peak"
(
    while sleep 1; do
        kb=0
        for pid in $(pgrep -f 'rerun_cli/rerun|bin/rerun' || true); do
            r="$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)"
            kb=$((kb + ${r:-0}))
        done
        if ((kb > $(cat "$peak"))); then echo "$kb" >"$peak"; fi
    done
) &
sampler=$!
start=$(date +%s)
rc=0
VIEWER_ARGS="--memory-limit $2" "$script_dir/viewer-screenshot.sh" "$1" "$3" || rc=$?
kill "$sampler" 2>/dev/null || true
wait "$sampler" 2>/dev/null || true
echo "viewer-memory: $1 with --memory-limit $2: peak RSS $(($(cat "$peak") / 1024)) MB over $(($(date +%s) - start)) s (exit $rc)"
rm -f "$peak"
exit "$rc"
