#!/usr/bin/env python3
"""gymnasium's reset distribution beside ours, for the shipped specs' parity test
(tests/e2e/gym_parity.rs): our resets use our RNG, so they are compared in distribution.

    gym_resets.py IN.json OUT.json

IN: [{"env": "Pusher-v5", "ours": [[qpos..., qvel...], ...]}, ...] (one row per seed).
OUT: per case {"env", "max_episode_steps" (gymnasium's TimeLimit), "p_values" (a two-sample
Kolmogorov-Smirnov test per entry of [qpos, qvel], ours against as many gymnasium resets,
seeds 10_000..), "constant_mismatch" (entries constant on one side and not the other, or
constant at different values)}.
"""

import json
import sys

import gymnasium as gym
import numpy as np
from scipy.stats import ks_2samp


def main():
    cases = json.load(open(sys.argv[1]))
    out = []
    for case in cases:
        ours = np.array(case["ours"], dtype=np.float64)
        env = gym.make(case["env"])
        theirs = []
        for k in range(len(ours)):
            env.reset(seed=10_000 + k)
            u = env.unwrapped
            theirs.append(np.concatenate([u.data.qpos, u.data.qvel]))
        theirs = np.array(theirs)
        p_values, mismatch = [], []
        for j in range(ours.shape[1]):
            a, b = ours[:, j], theirs[:, j]
            const_a, const_b = np.ptp(a) == 0, np.ptp(b) == 0
            if const_a or const_b:
                if not (const_a and const_b and a[0] == b[0]):
                    mismatch.append(j)
                p_values.append(1.0 if not mismatch or mismatch[-1] != j else 0.0)
            else:
                p_values.append(float(ks_2samp(a, b).pvalue))
        out.append({
            "env": case["env"],
            "max_episode_steps": env.spec.max_episode_steps,
            "p_values": p_values,
            "constant_mismatch": mismatch,
        })
        env.close()
    json.dump(out, open(sys.argv[2], "w"))


if __name__ == "__main__":
    main()
