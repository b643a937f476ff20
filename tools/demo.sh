#!/usr/bin/env bash
# The demo (README): installs MuJoCo if missing, builds `zo` in release, and attacks the
# shipped default victim (controller/victims/halfcheetah.onnx, HalfCheetah-v4) in time and
# in state with the baseline attacks, printing one summary per run. It uses starts where
# the victim runs well when clean (it flips from seeds 0 and 3; see the README).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash tools/setup.sh
cargo build --release --quiet -p zo-tools
zo=target/release/zo
victim=controller/victims/halfcheetah.onnx
echo "== clean: the default victim on the benchmark grid (γ ≡ 0), seeds 1, 2, 4 =="
"$zo" eval --env HalfCheetah-v4 --policy "$victim" --seeds 1,2,4
echo
echo "== state threat: random δ in the ε-ball, ε = 0.15 (normalized units) =="
"$zo" eval --env HalfCheetah-v4 --policy "$victim" --seeds 1,2,4 --attack random-obs --eps 0.15
echo
echo "== timing threat: alternating ±ΔT/2 actuation offsets, seed 1 =="
"$zo" rollout --env HalfCheetah-v4 --seed 1 --policy "$victim" --gamma alternating
echo
echo "== timing threat: uniformly random offsets, seed 1 =="
"$zo" rollout --env HalfCheetah-v4 --seed 1 --policy "$victim" --gamma random:0
echo
echo "The Zero-One search (optimized δ and γ schedules) arrives with the adversary issue."
echo "See 'zo --help', 'zo eval --help', 'zo rollout --help'."
