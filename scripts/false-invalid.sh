#!/usr/bin/env bash
# The false-INVALID rate of the default timing budgets (PERFORMANCE.md,
# "Realtime verdicts"): the shipped realtime tests and a plain 3 s realtime
# tip-in on the default [test.timing], N times each, on this machine as it
# is (run it quiet, RT granted; or under load with --no-rt to see that the
# budgets still catch broken timing):
#   CARGO_TARGET_DIR=... scripts/false-invalid.sh [N] [OUT_DIR] [-- EXTRA rig test ARGS]
# Prints the counts per test; every run's report is kept in OUT_DIR/NNN.json.
# Two layouts interleaved (one iteration each in turn, the same minutes for
# both): B='--set timing.placement=quiet-cpu' scripts/false-invalid.sh N OUT
# (reports OUT/NNN.json for the default, OUT/NNN-b.json for B's arguments).
set -euo pipefail
read -r -a b_args <<<"${B:-}"
n="${1:-50}"
out="${2:-$(mktemp -d -t clutch-hil-false-invalid-XXXX)}"
shift 2 || true
[[ "${1:-}" == "--" ]] && shift
repo="$(cd "$(dirname "$0")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$repo/target}"
rig="$target/release/rig"
suite="$out/suite"
mkdir -p "$suite"
cp "$repo"/rigs/hil/realtime-*.toml "$suite/"
cp -r "$repo"/rigs/hil/golden "$suite/"   # realtime-vs-lockstep's baseline
cat >"$suite/plain-realtime-tip-in.toml" <<'TOML'
name = "plain-realtime-tip-in"
description = "a plain 3 s realtime tip-in, linear controller, the default timing budget"
[drive]
gear = 2
duration_s = 3.0
engine_torque = [[1.0, 10.0], [1.1, 90.0]]
[controller]
name = "linear"
[test]
mode = "realtime"
[expect]
faults = []
TOML
for i in $(seq -w 1 "$n"); do
    "$rig" test "$suite" --json "$out/$i.json" --out "$out/runs-$i" "$@" >/dev/null 2>&1 || true
    rm -rf "$out/runs-$i"
    if [[ ${#b_args[@]} -gt 0 ]]; then
        "$rig" test "$suite" --json "$out/$i-b.json" --out "$out/runs-$i" "$@" "${b_args[@]}" >/dev/null 2>&1 || true
        rm -rf "$out/runs-$i"
    fi
done
python3 - "$out" <<'PY'
import glob, json, sys, collections
for layout, b in (("", False), ("B: ", True)):
    counts = collections.defaultdict(collections.Counter)
    for f in sorted(glob.glob(sys.argv[1] + "/[0-9]*.json")):
        if f.endswith("-b.json") != b:
            continue
        for t in json.load(open(f))["tests"]:
            counts[t["id"].rsplit("/", 1)[-1]][t["status"]] += 1
    for test, c in sorted(counts.items()):
        total = sum(c.values())
        print(f"{layout}{test:<32} {total:>3} runs: " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
PY
