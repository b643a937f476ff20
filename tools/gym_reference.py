#!/usr/bin/env python3
"""Runs gymnasium 1.4's own MuJoCo environments on given initial states and actions.

The parity tests feed our plants and this script the same cases and compare. This is a
test tool: the product never runs Python.

Input (JSON file): [{"env": "Hopper-v4", "qpos": [...], "qvel": [...],
                     "actions": [[...], ...], "continue_after_termination": bool}]
Output (JSON file): [{"observations": [[...], ...]   # initial one first
                      "rewards": [...], "terminated": [bool per step]}]
"""
import json
import sys
import warnings

import gymnasium as gym
import numpy as np


def run(case):
    kwargs = {"use_contact_forces": False} if case["env"] == "Ant-v4" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # v4 deprecation notices
        env = gym.make(case["env"], **kwargs).unwrapped
    env.reset(seed=0)
    env.set_state(np.array(case["qpos"], dtype=np.float64), np.array(case["qvel"], dtype=np.float64))
    obs = [env._get_obs().tolist()]
    rewards, terminated = [], []
    for action in case["actions"]:
        o, r, term, _, _ = env.step(np.array(action, dtype=np.float64))
        obs.append(o.tolist())
        rewards.append(float(r))
        terminated.append(bool(term))
        if term and not case.get("continue_after_termination", False):
            break
    env.close()
    return {"observations": obs, "rewards": rewards, "terminated": terminated}


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: gym_reference.py CASES.json OUT.json")
    with open(sys.argv[1]) as f:
        cases = json.load(f)
    out = [run(c) for c in cases]
    with open(sys.argv[2], "w") as f:
        json.dump({"gymnasium": gym.__version__, "results": out}, f)


if __name__ == "__main__":
    main()
