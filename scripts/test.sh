#!/usr/bin/env bash
# Quick start, command 2: the whole test suite (what CI runs).
# Installs missing system packages first; then builds once and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
# mesa-vulkan-drivers: lavapipe, the software Vulkan adapter the GPU tests run on.
# assimp-testmodels: the CMU motion-capture clips (/usr/share/assimp/models/BVH/).
# xvfb, x11-apps (xwd) and the X libraries winit loads: the real window's test.
scripts/ensure-deps.sh mesa-vulkan-drivers assimp-testmodels xvfb x11-apps \
  libx11-6 libx11-xcb1 libxcursor1 libxi6 libxrandr2 libxkbcommon-x11-0
export PATH="$HOME/.cargo/bin:$PATH"
# python-osc (PyPI): a real VMC peer for the VMC receiver's test.
if ! python3 -c 'import pythonosc' 2>/dev/null; then
  command -v python3 >/dev/null 2>&1 || scripts/ensure-deps.sh python3 python3-pip
  python3 -m pip --version >/dev/null 2>&1 || scripts/ensure-deps.sh python3-pip
  echo "vistel: installing python-osc from PyPI" >&2
  python3 -m pip install --quiet python-osc 2>/dev/null \
    || python3 -m pip install --quiet --break-system-packages python-osc
fi
# Mesa probes for a Wayland/X runtime dir; give it one so headless runs stay quiet.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
if [ ! -d ../shared/assets ]; then
  echo "note: ../shared/assets is missing; tests that read its models will fail and say so" >&2
fi
cargo test --workspace --locked "$@"
