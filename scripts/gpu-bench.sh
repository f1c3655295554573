#!/usr/bin/env bash
# The GPU numbers of issues 5 and 8 on a machine with a hardware GPU: the meeting
# polygonization benchmark (GPU path, CPU path, naive) and the whole-frame harness with the
# model's region grids on the GPU, rendering on the same GPU. Results go to ${OUT:-gpu-bench}/.
#
#   scripts/gpu-bench.sh            # needs a Vulkan driver for the GPU (and ../shared beside)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-gpu-bench}"
mkdir -p "$out"
cargo build --release --locked
./target/release/vistel bench --adapter gpu --polygonizer gpu --participants 1,4,16 \
    --json "$out/bench-gpu.json" --plot "$out/bench-gpu.png" 2>&1 | tee "$out/bench-gpu.log"
./target/release/vistel bench --adapter gpu --polygonizer cpu --participants 1,4,16 \
    --json "$out/bench-cpu.json" --plot "$out/bench-cpu.png" 2>&1 | tee "$out/bench-cpu.log"
cargo bench --locked --bench polygonize -- --noplot 2>&1 | tee "$out/polygonize.log"
