#!/usr/bin/env bash
# The demo (README): installs MuJoCo if missing, builds `zo` in release, and attacks the
# built-in default victim (controller/victims/halfcheetah.onnx, HalfCheetah-v4, compiled
# into zo as `--policy builtin`): clean, the baselines, a short Zero-One search in state and
# in time, its schedule replayed offline (exactly), then in real time on the three processes
# over iceoryx2 with an MCAP recording for Foxglove. Offline; about two minutes here.
# It uses starts where the victim runs well when clean (it flips from seeds 0 and 3).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$root"
bash tools/scripts/setup.sh
# A fresh build is about ten minutes on two cores: cargo's own progress shows it (a bar on
# a terminal, one "Compiling" line per crate otherwise); an up-to-date build prints one line.
echo "== building zo and the three real-time processes (release) =="
cargo build --release -p zo-tools -p plant_sim -p controller -p adversary
echo
zo=target/release/zo
out=${ZO_DEMO_DIR:-target/demo}
mkdir -p "$out"
run() { echo "\$ zo $*"; "$zo" "$@"; echo; }
echo "== clean: the default victim on the benchmark grid (γ ≡ 0), seeds 0..9 =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 0..9
echo "== baselines: random δ in the ε-ball (ε = 0.15, normalized units), then actuation jitter =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 0..9 --attack random-obs --eps 0.15
run eval --env HalfCheetah-v4 --policy builtin --seeds 0..9 --attack random-jitter
run eval --env HalfCheetah-v4 --policy builtin --seeds 0..9 --attack alternating-jitter
echo "== Zero-One attack, seed 1, 300 steps (τ = 20, 200 rollouts per partition) =="
for threat in obs time obs+time; do
  run optimize --env HalfCheetah-v4 --policy builtin --threat "$threat" --pgd directional \
    --tau 20 --budget 200 --steps 300 --seed 1 --out "$out/schedule-$threat.json"
done
echo "== the clean episode over the same 300 steps, then the combined schedule replayed =="
run eval --env HalfCheetah-v4 --policy builtin --seeds 1 --steps 300
run eval --env HalfCheetah-v4 --policy builtin --attack "schedule:$out/schedule-obs+time.json"
echo "The replayed total equals the one 'zo optimize' printed, bit for bit (--json shows all digits)."
echo
echo "== real time: plant_sim, controller and adversary processes over iceoryx2 shared memory =="
echo "   (speed 5: each 50 ms control period takes 10 ms of wall time; 300 steps = 3 s)"
run replay --schedule "$out/schedule-obs+time.json" --policy builtin --speed 5 --mcap "$out/replay.mcap"
run replay --schedule "$out/schedule-obs+time.json" --policy builtin --speed 5 --actuation faithful
echo "ideal actuation (each action applied at its scheduled instant) reproduces the offline total bit for"
echo "bit; faithful applies each action at its measured arrival, so this machine's latency acts on the plant."
echo "== online: the adversary process runs the Zero-One search itself, re-planning the 20 steps ahead from"
echo "   the state it observes on the faithful loop every 4 steps (receding horizon, the default for a"
echo "   threat that shifts time; each search fitted to the 40 ms four steps last at speed 5) =="
run replay --schedule "$out/schedule-obs+time.json" --policy builtin --speed 5 --actuation faithful --mode online \
  --save-schedule "$out/online-applied.json"
echo
echo "== live: the same processes under a baseline with no schedule (alternating ±ΔT/2 offsets) =="
run live --env HalfCheetah-v4 --policy builtin --attack alternating-jitter --seed 1 --steps 300 --speed 5
echo "== DubinsRejoin (the paper's section V-F): the built-in rejoin victim, collisions under attack =="
echo "   (5 initial conditions, budget 200; the full study is docs/results/dubins, 'zo report dubins')"
run eval --env DubinsRejoin --policy builtin --seeds 0..99 | sed -n 1,5p
run report dubins --seeds 0..4 --budget 200 --eps 0.02,0.3 --out "$out/dubins"
sed -n '/## The paper/,/## Every row/p' "$out/dubins/report.md"
run replay --schedule "$out/dubins/schedule-obs-eps0.3-seed0.json" --policy builtin --speed 0 --mcap "$out/dubins.mcap"
echo "Open $out/replay.mcap in Foxglove (File → Open local file), then Layouts → Import from file…"
echo "docs/foxglove/zo-layout.json: the robot in the 3D panel (the /scene topic: every MuJoCo geom),"
echo "reward, ‖δ‖∞ and γ per step, actuation error and hop latency, deadline misses, the /timing table."
echo "In $out/dubins.mcap the 3D panel shows both aircraft, the rejoin region and the collision radius"
echo "(set the panel's follow frame to \"lead\"); $out/dubins/trajectory.svg is Fig 7."
echo "Schedules are in $out (format: schedules/SCHEDULE.md). See 'zo optimize --help', 'zo replay --help'."
