#!/usr/bin/env bash
# The demo (README): installs MuJoCo if missing, builds `zo` in release, and attacks the
# built-in default victim (controller/victims/halfcheetah.onnx, HalfCheetah-v4, compiled
# into zo as `--policy builtin`): clean, the baselines, then a short Zero-One search in
# state and in time whose schedule is replayed exactly. Offline; about two minutes here.
# It uses starts where the victim runs well when clean (it flips from seeds 0 and 3).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash tools/setup.sh
cargo build --release --quiet -p zo-tools
zo=target/release/zo
out=${ZO_DEMO_DIR:-target/demo}
mkdir -p "$out"
run() { echo "\$ zo $*"; "$zo" "$@"; echo; }
echo "== clean: the default victim on the benchmark grid (γ ≡ 0), seeds 1, 2, 4 =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 1,2,4
echo "== baselines: random δ in the ε-ball (ε = 0.15, normalized units), then actuation jitter =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 1,2,4 --attack random-obs --eps 0.15
run eval --env HalfCheetah-v4 --policy builtin --seeds 1,2,4 --attack random-jitter
run eval --env HalfCheetah-v4 --policy builtin --seeds 1,2,4 --attack alternating-jitter
echo "== Zero-One attack, seed 1, 300 steps (τ = 20, 200 rollouts per partition) =="
for threat in obs time obs+time; do
  run optimize --env HalfCheetah-v4 --policy builtin --threat "$threat" --pgd directional \
    --tau 20 --budget 200 --steps 300 --seed 1 --out "$out/schedule-$threat.json"
done
echo "== the clean episode over the same 300 steps, then the combined schedule replayed =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 1 --steps 300
run eval --env HalfCheetah-v4 --policy builtin --attack "schedule:$out/schedule-obs+time.json"
echo "The replayed total equals the one 'zo optimize' printed, bit for bit (--json shows all digits)."
echo "Schedules are in $out (format: schedules/SCHEDULE.md). See 'zo optimize --help'."
