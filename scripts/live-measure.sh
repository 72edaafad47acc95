#!/usr/bin/env bash
# Plant deadline misses of realtime tip-ins with and without `--live`, in one
# sitting, alternating (issue 31: within 1.2x).
#
#   scripts/live-measure.sh [RUNS_PER_ARM] [OUT_DIR]
#
# `--live` streams to a headless Rerun viewer on this machine that saves what
# it gets (`rerun --bind 127.0.0.1 --port P --save`): the viewer's own CPU is
# on the rig's cores too, the harder case. Each live run's file is then
# diffed against its trace.rrd (`rig inspect --diff`). Prints one line per
# run and the totals; needs target/release/rig (cargo build --release) and
# the pinned rerun (scripts/rerun-cli.sh).
set -euo pipefail
n="${1:-5}"
out="$(realpath -m "${2:-runs/live-measure-$(date -u +%Y%m%dT%H%M%S)}")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rig="${RIG:-${CARGO_TARGET_DIR:-$here/target}/release/rig}"
wrapper="$("$here/scripts/rerun-cli.sh")"
rerun="$(ls "$(dirname "$wrapper")"/../lib/python3*/site-packages/rerun_sdk/rerun_cli/rerun | head -1)"
mkdir -p "$out"

field() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(eval(sys.argv[2]))" "$1" "$2"; }

printf '%-6s %-3s %8s %8s %10s %10s %s\n' arm run misses maxrun p999_us max_us live
for i in $(seq 1 "$n"); do
    for arm in plain live; do
        dir="$out/$arm-$i"
        if [[ $arm == live ]]; then
            port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
            CI=1 "$rerun" --bind 127.0.0.1 --port "$port" --save "$dir.live.rrd" >"$dir.rerun.log" 2>&1 &
            rpid=$!
            for _ in $(seq 100); do (echo >/dev/tcp/127.0.0.1/"$port") 2>/dev/null && break; sleep 0.1; done
            "$rig" run tip-in --quiet --out "$dir" --live "127.0.0.1:$port" || true
            sleep 1
            kill "$rpid"; wait "$rpid" 2>/dev/null || true
            diff=$("$rig" inspect "$dir.live.rrd" --diff "$dir/trace.rrd" 2>/dev/null | grep -o '[0-9]* differ' || echo "diff failed")
            live="$(field "$dir/summary.json" "d['trace']['live']['end']+' sent '+str(d['trace']['live']['sent'])+' not sent '+str(d['trace']['live']['dropped']+d['trace']['live']['undelivered'])"); $diff"
        else
            "$rig" run tip-in --quiet --out "$dir" || true
            live="-"
        fi
        s="$dir/summary.json"
        printf '%-6s %-3s %8s %8s %10s %10s %s\n' "$arm" "$i" \
            "$(field "$s" "d['timing']['plant']['deadline_misses']")" \
            "$(field "$s" "d['timing']['plant']['max_consecutive_misses']")" \
            "$(field "$s" "d['timing']['plant']['wake_late_us']['p999']")" \
            "$(field "$s" "d['timing']['plant']['wake_late_us']['max']")" "$live"
    done
done | tee "$out/table.txt"
python3 - "$out/table.txt" <<'PY'
import sys
rows=[l.split() for l in open(sys.argv[1]) if l.startswith(('plain','live'))]
for arm in ('plain','live'):
    r=[x for x in rows if x[0]==arm]
    print(f"{arm}: runs {len(r)}, plant misses total {sum(int(x[2]) for x in r)}, per run {[int(x[2]) for x in r]}, max wake-late {max(float(x[5]) for x in r):.1f} us")
p=sum(int(x[2]) for x in rows if x[0]=='plain'); l=sum(int(x[2]) for x in rows if x[0]=='live')
print(f"ratio live/plain misses: {l/p:.2f}" if p else f"plain had 0 misses; live {l}")
PY
