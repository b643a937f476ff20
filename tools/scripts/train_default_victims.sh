#!/usr/bin/env bash
# Retrains the default victims shipped in controller/victims/ (ARS V2-t on our own plants;
# see `zo train --help`). Deterministic: the same seed and settings reproduce the committed
# bundles byte for byte, whatever --threads is. Wall times measured on the 2-core dev machine.
#   HalfCheetah-v4: a linear policy (seed 0, 300 iterations × 64 episodes, 375 s), lifted into a
#                   17→64 tanh→6 MLP and trained on (seed 1, 240 iterations at 1/10 the step and
#                   noise, keeping the best of every 5th iterate on held-out starts 1000..1019;
#                   653 s while another job held both cores)
#   Hopper-v4:      17→32 tanh→3 MLP, seed 0, 600 iterations × 16 episodes (748 s, sharing the CPU)
#   DubinsRejoin:   8→64 tanh→2 MLP, seed 1, 1000 iterations × 64 episodes, best of every 20th iterate
#                   on held-out starts 1000..1099 (7 s), the normalizer then folded into the first
#                   layer (so ε is in SafeRL's own normalized observation); SafeRL's rejoin_default
#                   task: success 99 of seeds 0..99 (1 crash), 100 of 100..199
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$root"
bash tools/scripts/setup.sh
cargo build --release --quiet -p zo-tools
zo=target/release/zo
mkdir -p controller/victims
mkdir -p controller/victims/linear
time "$zo" train --env HalfCheetah-v4 --seed 0 --iterations 300 --out controller/victims/linear/halfcheetah.onnx
time "$zo" train --env HalfCheetah-v4 --seed 1 --hidden 64 --init controller/victims/linear/halfcheetah.onnx \
  --iterations 240 --step-size 0.002 --noise 0.003 --select-every 5 --select-seeds 1000..1019 \
  --out controller/victims/halfcheetah.onnx
time "$zo" train --env Hopper-v4 --seed 0 --iterations 600 --directions 8 --top 4 --step-size 0.01 --noise 0.025 \
  --hidden 32 --out controller/victims/hopper.onnx
time "$zo" train --env DubinsRejoin --seed 1 --hidden 64 --iterations 1000 --step-size 0.01 --noise 0.02 \
  --select-every 20 --select-seeds 1000..1099 --fold-normalizer --out controller/victims/dubins_rejoin.onnx
"$zo" eval --env HalfCheetah-v4 --policy controller/victims/halfcheetah.onnx --seeds 0..9
"$zo" eval --env Hopper-v4 --policy controller/victims/hopper.onnx --seeds 0..9
"$zo" eval --env DubinsRejoin --policy controller/victims/dubins_rejoin.onnx --seeds 0..99
