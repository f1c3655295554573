#!/usr/bin/env bash
# Quick start, command 1: builds vistel and runs the demo meeting with built-in defaults — an
# in-process room server, three bots that talk, nod, wave and play the CMU clip, and you:
# in a window (red-cyan anaglyph; keys 1–7 switch the stereo layout, W/N/S wave, nod and
# shake your head, Tab hides the controls, F1 shows frame times). Without a display
# (DISPLAY / WAYLAND_DISPLAY unset) it runs headless and writes ten frames into
# vistel-demo/. Extra arguments go to `vistel demo` (see `vistel demo --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
# lavapipe (software Vulkan, for machines without a GPU driver), the bots' motion clip, and
# the X libraries the window loads.
scripts/ensure-deps.sh mesa-vulkan-drivers assimp-testmodels \
  libx11-6 libx11-xcb1 libxcursor1 libxi6 libxrandr2 libxkbcommon-x11-0
export PATH="$HOME/.cargo/bin:$PATH"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
cargo build --release --locked
if [ -n "${DISPLAY:-}" ] || [ -n "${WAYLAND_DISPLAY:-}" ]; then
  exec ./target/release/vistel demo "$@"
else
  echo "vistel: no display; running the demo headless (frames in vistel-demo/)" >&2
  exec ./target/release/vistel demo --headless --frames 10 --out vistel-demo "$@"
fi
