#!/usr/bin/env bash
# Quick start, command 1: builds vistel and renders the meeting with built-in defaults:
# four participants seated in the room, written to vistel-meeting.png (mono) and
# vistel-meeting-anaglyph.png (red-cyan stereo). Extra arguments go to both renders
# (see `cargo run --release -- render --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/ensure-deps.sh mesa-vulkan-drivers
export PATH="$HOME/.cargo/bin:$PATH"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --release --locked
./target/release/vistel render --out vistel-meeting.png "$@"
./target/release/vistel render --stereo anaglyph --out vistel-meeting-anaglyph.png "$@"
echo "wrote vistel-meeting.png and vistel-meeting-anaglyph.png"
