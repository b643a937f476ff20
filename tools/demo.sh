#!/usr/bin/env bash
# The demo (README): installs MuJoCo if missing, builds `zo` in release, and runs the
# default plant (HalfCheetah-v4) for one 1000-step episode on the benchmark grid and
# again under the alternating ±ΔT/2 actuation-jitter baseline, printing both summaries.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash tools/setup.sh
cargo build --release --quiet -p zo-tools
zo=target/release/zo
echo "== clean: benchmark timing (γ ≡ 0) =="
"$zo" rollout --env HalfCheetah-v4 --seed 0 --random-actions 0 --steps 1000
echo
echo "== timing threat: alternating ±ΔT/2 offsets, same actions =="
"$zo" rollout --env HalfCheetah-v4 --seed 0 --random-actions 0 --steps 1000 --gamma alternating
echo
echo "The plant is driven by random actions here; trained victims and the Zero-One attack"
echo "arrive with the controller and adversary issues. See 'zo rollout --help'."
