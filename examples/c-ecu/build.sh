#!/usr/bin/env bash
# Builds the C client library (cargo, crate bus/client) and this ECU (the
# system C compiler) and prints the ECU's path: $1, default <target>/c-ecu/ecu.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
exe="${1:-$target/c-ecu/ecu}"
cargo build --release --quiet -p clutch-hil-client --manifest-path "$root/Cargo.toml"
mkdir -p "$(dirname "$exe")"
# The static library holds iceoryx2 and Rust's std; these are the system
# libraries it needs (`cargo rustc -p clutch-hil-client --release -- --print native-static-libs`).
"${CC:-cc}" -std=c11 -O2 -Wall -Wextra -Werror -pedantic -I "$root/bus/include" \
    "$root/examples/c-ecu/ecu.c" "$target/release/libclutch_hil_client.a" \
    -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc -o "$exe"
echo "$exe"
