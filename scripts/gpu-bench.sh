#!/usr/bin/env bash
# The GPU numbers of issues 5 and 8 on a machine with a hardware GPU: the meeting
# polygonization benchmark (GPU path, CPU path, naive), the whole-frame harness with the
# model's region grids on the GPU, rendering on the same GPU, and the window client's
# headless demo with its regions on the GPU and on the CPU (what `--polygonizer auto`
# chooses between). Results go to ${OUT:-gpu-bench}/.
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
for p in gpu cpu; do
    ./target/release/vistel demo --headless --frames 30 --fps 10 --polygonizer "$p" \
        --out "$out/demo-$p" 2>&1 | tee "$out/demo-$p.log"
done
