#!/usr/bin/env bash
# The README's tutorial, "Attack your own controller", as one script: your MJCF and a
# Stable-Baselines3 zip to an attack, its real-time replay with an MCAP, and a report.
# Usage: bash tools/scripts/tutorial.sh [OUT]   (default OUT: target/tutorial; ZO overrides the binary)
# tools/zo/tests/cli/tutorial.rs runs it, so the README's commands stay the ones that work.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$root"
out=${1:-target/tutorial}
if [ -z "${ZO:-}" ]; then
  bash tools/scripts/setup.sh >/dev/null
  cargo build --release --quiet -p zo-tools -p plant_sim -p controller -p adversary
  ZO=target/release/zo
fi
zo() { "$ZO" "$@"; }
mkdir -p "$out"

# 1. Your robot: an MJCF (here gymnasium's hopper, standing in for yours) and a spec file
#    that says what the controller observes, the reward, when it falls and how it starts.
cp .deps/mujoco/models/hopper.xml "$out/my_robot.xml"
cat > "$out/my_robot.toml" <<'TOML'
name = "MyRobot"
mjcf = "my_robot.xml"
frame_skip = 4
observation = [{ of = "qpos[1:]" }, { of = "qvel", clip = 10.0 }]
reward = [{ forward_velocity = "qpos[0]" }, { constant = 1.0 }, { ctrl_cost = 1e-3 }]
healthy = [
  { of = "qpos[2:]", within = 100.0 },
  { of = "qvel", within = 100.0 },
  { of = "qpos[1]", above = 0.7 },
  { of = "qpos[2]", above = -0.2, below = 0.2 },
]

[reset]
position_noise = 5e-3
velocity_noise = 5e-3

[attack]
eps = 0.075
TOML
zo rollout --env "$out/my_robot.toml" --seed 0 --random-actions 0 --steps 50

# 2. Your controller: a Stable-Baselines3 model.save zip (here SB3's PPO trained 1.4M steps
#    on gymnasium's Hopper-v4, whose observation the spec reproduces), imported torch-free.
zo import-sb3 docs/tutorial/ppo_hopper.zip --env "$out/my_robot.toml" --out "$out/ppo.onnx"
zo eval --env "$out/my_robot.toml" --policy "$out/ppo.onnx" --seeds 0..9

# 3. The attack: the Zero-One search over observations and actuation times, offline.
zo optimize --env "$out/my_robot.toml" --policy "$out/ppo.onnx" --threat obs+time --budget 200 \
  --out "$out/attack.json"
zo eval --env "$out/my_robot.toml" --policy "$out/ppo.onnx" --attack "schedule:$out/attack.json"

# 4. The same attack on the three real-time processes, recorded for Foxglove.
zo replay --schedule "$out/attack.json" --policy "$out/ppo.onnx" --speed 1 --mcap "$out/attack.mcap"

# 5. A report: how much scheduler jitter this controller takes.
zo study jitter --env "$out/my_robot.toml" --policy "$out/ppo.onnx" --out "$out/jitter"
