#!/usr/bin/env bash
# The realtime main job on the built-in plant against the exported FMU as
# the plant, alternating, in one sitting (PERFORMANCE.md, "FMI"):
#   CARGO_TARGET_DIR=... scripts/fmu-measure.sh [PAIRS] [OUT_DIR]
# Prints one line per run: the plant loop's misses, wake-up lateness p99 /
# p99.9 / max, execution p50 / p99 [µs] and the first shuffle p2p. Needs the
# binaries built (cargo build --release --workspace) and a quiet machine.
set -euo pipefail
pairs="${1:-5}"
out="${2:-$(mktemp -d -t clutch-hil-fmu-measure-XXXX)}"
target="${CARGO_TARGET_DIR:-$(cd "$(dirname "$0")/.." && pwd)/target}"
rig="$target/release/rig"
mkdir -p "$out"
"$rig" fmu export --out "$out/driveline.fmu" >/dev/null
for i in $(seq 1 "$pairs"); do
    for kind in built-in fmu; do
        dir="$out/$kind-$i"
        extra=()
        [[ $kind == fmu ]] && extra=(--set "plant.fmu=$out/driveline.fmu")
        "$rig" run tip-in --out "$dir" --quiet "${extra[@]}" >/dev/null 2>&1 || true
        python3 - "$dir" "$kind-$i" <<'PY'
import json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
t = s["timing"]["plant"]
w, e = t["wake_late_us"], t["exec_us"]
print(f"{sys.argv[2]:<12} {s['outcome']:<10} misses {t['deadline_misses']:>3}  wake p99/p99.9/max "
      f"{w['p99']:.1f} / {w['p999']:.1f} / {w['max']:.0f}  exec p50/p99 {e['p50']:.2f} / {e['p99']:.2f}  "
      f"first p2p {s['metrics']['accel_p2p_first_mps2']:.4f}")
PY
    done
done
