#!/usr/bin/env bash
# Quick start, command 2: the whole test suite (what CI runs).
# Installs missing system packages first; then builds once and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
# mesa-vulkan-drivers: lavapipe, the software Vulkan adapter the GPU tests run on.
# assimp-testmodels: the CMU motion-capture clips (/usr/share/assimp/models/BVH/).
scripts/ensure-deps.sh mesa-vulkan-drivers assimp-testmodels
export PATH="$HOME/.cargo/bin:$PATH"
# Mesa probes for a Wayland/X runtime dir; give it one so headless runs stay quiet.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
if [ ! -d ../shared/assets ]; then
  echo "note: ../shared/assets is missing; tests that read its models will fail and say so" >&2
fi
cargo test --workspace --locked "$@"
