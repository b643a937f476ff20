#!/usr/bin/env python3
"""The SB3 models whose settings decide the policy beyond the state dict (issue: imports
that are never silently wrong), saved by SB3 itself, with SB3's own predict() actions:

  ppo_sde_squash   PPO, use_sde=True, squash_output=True: predict = unscale(tanh(mean))
  ppo_sde          PPO, use_sde=True: predict = clip(mean) (the deterministic gSDE action)
  sac_sde          SAC, use_sde=True: mu = Linear then Hardtanh(±clip_mean = 2), then tanh
  sac_empty_arch   SAC, net_arch pi = []: mu straight on the observation
  ddpg             DDPG (a TD3Policy)
  ppo_extractor    PPO with a custom features_extractor_class (tools/dev/sb3_custom_extractor.py):
                   zo refuses it (its weights sit before the policy MLP)

Each NAME.zip (model.save) has NAME.json beside it: the 50 observations of
make_sb3_fixtures.py and model.predict(obs, deterministic=True) for each. Same venv as
make_sb3_fixtures.py (torch + SB3 2.9.2); CI never runs it, the outputs are committed.

    /work/sb3-venv/bin/python tools/dev/make_sb3_setting_fixtures.py [--out DIR]
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import make_sb3_fixtures as base  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=base.DEFAULT_OUT)
    args = parser.parse_args()
    import gymnasium as gym
    import mujoco
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3 import DDPG, PPO, SAC

    from sb3_custom_extractor import LinearExtractor

    torch.set_num_threads(1)
    on_policy = dict(n_steps=256, batch_size=64, n_epochs=2)
    off_policy = dict(learning_starts=200, buffer_size=2000, batch_size=64)
    arch = dict(pi=[32, 32], qf=[16, 16])
    models = {
        "ppo_sde_squash": (PPO, dict(net_arch=[32, 32], squash_output=True), dict(use_sde=True, **on_policy)),
        "ppo_sde": (PPO, dict(net_arch=[32, 32]), dict(use_sde=True, **on_policy)),
        "sac_sde": (SAC, dict(net_arch=arch), dict(use_sde=True, **off_policy)),
        "sac_empty_arch": (SAC, dict(net_arch=dict(pi=[], qf=[16, 16])), off_policy),
        "ddpg": (DDPG, dict(net_arch=arch), off_policy),
        "ppo_extractor": (PPO, dict(net_arch=[32], features_extractor_class=LinearExtractor), on_policy),
    }
    observations = base.sample_observations()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, (algo, policy_kwargs, kwargs) in models.items():
        print(f"training {name}", flush=True)
        env = gym.make(base.ENV_ID)
        model = algo("MlpPolicy", env, seed=base.SEED, policy_kwargs=policy_kwargs, verbose=0, device="cpu", **kwargs)
        model.learn(total_timesteps=1024)
        model.save(args.out / f"{name}.zip")
        actions = [model.predict(o, deterministic=True)[0] for o in observations]
        described = {k: (v.__module__ + "." + v.__name__ if isinstance(v, type) else v) for k, v in policy_kwargs.items()}
        record = {
            "algo": algo.__name__,
            "env": base.ENV_ID,
            **base.library_versions(sb3, torch, gym, mujoco),
            "seed": base.SEED,
            "total_timesteps": 1024,
            "policy_kwargs": described,
            "constructor": {k: v for k, v in kwargs.items()},
            "observations": [[float(v) for v in o] for o in observations],
            "actions": [[float(v) for v in a] for a in actions],
            "notes": f"{name}: {__doc__.split(name, 1)[1].splitlines()[0].strip()}",
        }
        with open(args.out / f"{name}.json", "w") as f:
            json.dump(record, f, indent=1)
            f.write("\n")
        env.close()


if __name__ == "__main__":
    main()
