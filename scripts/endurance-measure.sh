#!/usr/bin/env bash
# A long realtime run and what it costs over time (issue 30, item 4).
#
#   scripts/endurance-measure.sh [DURATION_S] [OUT_DIR]
#
# Runs `rig run endurance --set drive.duration_s=DURATION_S` (default 3600)
# in realtime and samples every 30 s: the resident memory of each process
# (rig, viewer, plant-rt, actuator-model, controller-rt) and the size of
# trace.rrd (`samples.csv`). Afterwards every reader opens the trace, each
# timed with its peak memory (/usr/bin/time): rig inspect, rig export
# --mdf4, rig replay. Needs target/release/ built.
set -euo pipefail
dur="${1:-3600}"
out="$(realpath -m "${2:-runs/endurance-$(date -u +%Y%m%dT%H%M%S)}")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rig="${RIG:-${CARGO_TARGET_DIR:-$here/target}/release/rig}"
mkdir -p "$out"
run="$out/run"
"$rig" run endurance --set "drive.duration_s=$dur" --quiet --out "$run" >"$out/rig.out" 2>"$out/rig.err" &
rpid=$!
echo "t_s,rig_kb,viewer_kb,plant_kb,actuator_kb,controller_kb,trace_bytes,viewer_cpu_s,plant_cpu_s" >"$out/samples.csv"
t0=$(date +%s)
rss() { ps -C "$1" -o rss= 2>/dev/null | awk '{s+=$1} END {print s+0}'; }
# Cumulative CPU time (user + system, s) of every process of that name.
cpu() { ps -C "$1" -o times= 2>/dev/null | awk '{s+=$1} END {print s+0}'; }
while kill -0 "$rpid" 2>/dev/null; do
    t=$(( $(date +%s) - t0 ))
    size=$(stat -c %s "$run/trace.rrd" 2>/dev/null || echo 0)
    echo "$t,$(rss rig),$(rss viewer),$(rss plant-rt),$(rss actuator-model),$(rss controller-rt),$size,$(cpu viewer),$(cpu plant-rt)" >>"$out/samples.csv"
    sleep 30
done
wait "$rpid" || echo "rig exited $?" >>"$out/rig.err"
timed() { local name="$1"; shift; /usr/bin/time -f "$name: %e s wall, %M kB max resident" "$@" >"$out/$name.out" 2>"$out/$name.err" || echo "$name failed: $(tail -1 "$out/$name.err")"; tail -1 "$out/$name.err"; }
timed inspect "$rig" inspect "$run/trace.rrd"
timed export "$rig" export "$run" --mdf4 --out "$out/trace.mf4"
timed replay "$rig" replay "$run" --out "$out/replay" --quiet
python3 - "$out" <<'PY'
import csv, json, sys
out = sys.argv[1]
s = json.load(open(f"{out}/run/summary.json"))
rows = list(csv.DictReader(open(f"{out}/samples.csv")))
first = next(r for r in rows if int(r["viewer_kb"]) > 0)
last = rows[-1]
t = s["timing"]
print(f"outcome {s['outcome']}, {s['duration_s']} s simulated, {s['wall_s']:.0f} s wall")
for p in ("plant", "actuator", "controller"):
    x = t[p]
    print(f"  {p}: {x['cycles']} cycles, {x['deadline_misses']} misses (longest run {x['max_consecutive_misses']}), wake-late p99.9 {x['wake_late_us']['p999']} us, max {x['wake_late_us']['max']} us")
print(f"  trace: {s['trace']['samples']} samples, {s['trace']['dropped']} dropped; {int(last['trace_bytes'])/1e6:.0f} MB")
print(f"  viewer RSS {first['viewer_kb']} kB at {first['t_s']} s -> {last['viewer_kb']} kB at {last['t_s']} s")
ticks = t["plant"]["cycles"]
lastcpu = [r for r in rows if float(r.get("viewer_cpu_s") or 0) > 0]
if lastcpu and ticks:
    v = float(lastcpu[-1]["viewer_cpu_s"])
    print(f"  logger CPU {v:.1f} s by {lastcpu[-1]['t_s']} s wall, {v / ticks * 1e6:.2f} us per plant tick (of {ticks})")
PY
