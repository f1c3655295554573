#!/usr/bin/env bash
# Quick start, command 1: builds vistel and runs its demo with built-in defaults.
# Extra arguments go to `vistel demo` (see `cargo run --release -- demo --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-deps.sh
export PATH="$HOME/.cargo/bin:$PATH"
exec cargo run --release --locked -- demo "$@"
