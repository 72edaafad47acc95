#!/usr/bin/env bash
# The logger's peak memory over a long run, fast: a lockstep run of the
# built-in endurance drive cycle for D simulated seconds (lockstep runs the
# real processes and the real logger, faster than real time), the logger's
# RSS polled every 0.2 s (PERFORMANCE.md, "Endurance"):
#   CARGO_TARGET_DIR=... scripts/logger-rss.sh D OUT_DIR
set -euo pipefail
d="$1"
out="$2"
repo="$(cd "$(dirname "$0")/.." && pwd)"
rig="${CARGO_TARGET_DIR:-$repo/target}/release/rig"
"$rig" run endurance --mode lockstep --set drive.duration_s="$d" --out "$out" >"$out.log" 2>&1 &
pid=$!
max=0
start=$(date +%s.%N)
while kill -0 "$pid" 2>/dev/null; do
    r=$( (ps -C viewer -o rss= || true) | sort -n | tail -1 | tr -d ' ')
    if [[ -n "$r" && "$r" -gt "$max" ]]; then max=$r; fi
    sleep 0.2
done
wait "$pid"
end=$(date +%s.%N)
echo "simulated $d s: logger RSS max $((max / 1024)) MB, wall $(echo "$end - $start" | bc) s, trace $(du -m "$out/trace.rrd" | cut -f1) MB"
