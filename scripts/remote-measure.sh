#!/usr/bin/env bash
# The measurements of PERFORMANCE.md, "The ECU on another host": on a pair of
# test hosts (scripts/netns-ecu.sh, root), the main job with the built-in ECU
# on the ECU host N times (rig run tip-in --remote-listen / rig remote --ecu),
# the plain local main job L times and in-process once, one table row each;
# then `rig bench --remote` against `rig remote --echo`. Quiet machine only.
#
#   scripts/remote-measure.sh [N=5] [L=3] [BENCH_SECONDS=10]
#
# Binaries from $CARGO_TARGET_DIR/release or target/release (build first:
# cargo build --release --workspace); results under runs/remote-measure-<time>/.
set -euo pipefail
N=${1:-5}; L=${2:-3}; SECS=${3:-10}
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
S="$repo/scripts/netns-ecu.sh"
RIG="${CARGO_TARGET_DIR:-$repo/target}/release/rig"
[[ -x "$RIG" ]] || { echo "no $RIG: cargo build --release --workspace" >&2; exit 2; }
OUT="$repo/runs/remote-measure-$(date -u +%Y%m%dT%H%M%S)"   # not under /tmp: the ECU host's /tmp is its own
EP=tcp/10.77.0.1:7447
mkdir -p "$OUT"
trap '"$S" down rm >/dev/null 2>&1 || true' EXIT
"$S" up rm

session_from() {  # wait for FILE to name a session (connect.json or the bench's stderr)
    for _ in $(seq 1 600); do
        if [[ -f "$1" ]]; then
            s=$(grep -o -E '("session_id": |--session )[0-9]+' "$1" | head -1 | grep -o -E '[0-9]+$' || true)
            [[ -n "$s" ]] && { echo "$s"; return; }
        fi
        sleep 0.1
    done
    echo "no session in $1" >&2; exit 1
}

for i in $(seq 1 "$N"); do
    d="$OUT/remote-$i"
    "$S" rig rm "$RIG" run tip-in --remote-listen "$EP" --out "$d" --quiet --connect-timeout 60 >"$d.out" 2>"$d.err" &
    rig_pid=$!
    sess=$(session_from "$d/connect.json")
    "$S" ecu rm "$RIG" remote --connect "$EP" --session "$sess" --out "$OUT/ecu-$i" --ecu 2>"$OUT/ecu-$i.err"
    wait "$rig_pid" || echo "remote $i: rig exit $?" >&2
done
for i in $(seq 1 "$L"); do
    "$RIG" run tip-in --out "$OUT/local-$i" --quiet >/dev/null 2>&1 || echo "local $i failed" >&2
done
"$RIG" run tip-in --mode inprocess --out "$OUT/inprocess" --quiet >/dev/null 2>&1

python3 - "$OUT" <<'PY'
import glob, json, os, sys
out = sys.argv[1]
print("| run | outcome | clutch work | first p2p | misses plant / act / ECU | sensor → actuation p50 / p99 | sensors → ECU age p50 / max [µs] | ECU → actuator age p50 / max [µs] | lost | fail-safe / silent | bridge CPU per ECU cycle, rig / ECU host |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for d in sorted(glob.glob(out + "/remote-*/")) + sorted(glob.glob(out + "/local-*/")) + [out + "/inprocess/"]:
    s = json.load(open(d + "summary.json"))
    m, t = s["metrics"], s.get("timing") or {}
    links, e2e = t.get("links") or {}, t.get("e2e_latency_us") or {}
    age = lambda l, k: (links.get(l) or {}).get("fresh_age_us", {}).get(k)
    f = lambda v: "—" if v is None else f"{v:.0f}"
    miss = " / ".join(f((t.get(p) or {}).get("deadline_misses")) for p in ("plant", "actuator", "controller"))
    r = s.get("remote")
    kinds = [x["kind"] for x in s["faults"]]
    cycles = ((t.get("controller") or {}).get("cycles") or 1000)
    cpu = lambda k: ((r.get(k) or {}).get("cpu_s", 0) + (r.get(k) or {}).get("zenoh_cpu_s", 0)) * 1e6 / cycles
    bridge = f"{cpu('rig'):.0f} / {cpu('ecu_host'):.0f} µs" if r else "—"
    print(f"| {os.path.basename(d.rstrip('/'))} | {s['outcome']} | {m['clutch_work_j']:.1f} J | {m['accel_p2p_first_mps2']:.4f} | {miss} | "
          f"{f(e2e.get('p50'))} / {f(e2e.get('p99'))} µs | {f(age('sensors_controller', 'p50'))} / {f(age('sensors_controller', 'max'))} | "
          f"{f(age('controller_actuator', 'p50'))} / {f(age('controller_actuator', 'max'))} | "
          f"{sum(r['lost'].values()) if r else '—'} | {kinds.count('failsafe')} / {kinds.count('external-silent')} | "
          f"{bridge} |")
PY

"$S" rig rm "$RIG" bench --seconds "$SECS" --rt-priority 80 --remote "$EP" --out "$OUT/bench" --json "$OUT/bench.json" >"$OUT/bench.out" 2>"$OUT/bench.err" &
bench_pid=$!
sess=$(session_from "$OUT/bench.err")
"$S" ecu rm "$RIG" remote --connect "$EP" --session "$sess" --out "$OUT/echo" --echo 2>"$OUT/echo.err"
wait "$bench_pid"
grep -E "round trip|end-to-end" "$OUT/bench.out"
echo "written to $OUT"
