#!/bin/sh
# Fuzz the network decoders with cargo-fuzz (libFuzzer; needs a nightly toolchain):
# pose packets, ack datagrams and relayed packets, OSC/VMC, room tokens, control messages.
#   scripts/fuzz.sh [RUNS]        (default 1000000 runs per target)
# Exits non-zero if any target finds a crash (the log and the input are named).
set -u
runs="${1:-1000000}"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked || exit 1
rustup toolchain list | grep -q nightly || rustup toolchain install nightly --profile minimal || exit 1
cd "$(dirname "$0")/../crates/net" || exit 1
status=0
for t in pose_packet relay osc_vmc token control; do
    log="${TMPDIR:-/tmp}/vistel-fuzz-$t.log"
    if cargo +nightly fuzz run -O "$t" -- -runs="$runs" -max_len=1200 -use_value_profile=1 >"$log" 2>&1; then
        echo "$t: $(grep -E 'Done [0-9]+ runs' "$log")"
    else
        echo "$t: FAILED, see $log"
        status=1
    fi
done
exit $status
