#!/usr/bin/env python3
"""Runs gymnasium 1.4's own MuJoCo environments on given initial states and actions.

The parity tests feed our plants and this script the same cases and compare. This is a
test tool: the product never runs Python.

Input (JSON file): [{"env": "Hopper-v4", "qpos": [...], "qvel": [...],
                     "actions": [[...], ...], "continue_after_termination": bool,
                     "gamma": [0, g1, ...] (optional), "timing": "exact" | "scaled"}]

With "gamma", step i holds its action for d_i = dt + g[i+1] - g[i] (DESIGN.md section 3),
written here from the definition, independently of the Rust code:
- "scaled": the model timestep is set to d_i / frame_skip and gymnasium's own env.step
  runs, so its reward already uses dt = d_i;
- "exact": floor(d_i / h) MuJoCo steps of h, then one step of the remainder, on the env's
  model and data; the observation is the env's own _get_obs, and the reward is the env's
  formula with dt = d_i, evaluated from its own helpers.
Output (JSON file): [{"observations": [[...], ...]   # initial one first
                      "rewards": [...], "terminated": [bool per step]}]
"""
import json
import sys
import warnings

import gymnasium as gym
import mujoco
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
    gamma = case.get("gamma")
    for i, action in enumerate(case["actions"]):
        action = np.array(action, dtype=np.float64)
        if gamma is None:
            o, r, term, _, _ = env.step(action)
        else:
            d = env.dt + gamma[i + 1] - gamma[i]
            o, r, term = held_step(env, case["env"], action, max(d, 0.0), case["timing"])
        obs.append(o.tolist())
        rewards.append(float(r))
        terminated.append(bool(term))
        if term and not case.get("continue_after_termination", False):
            break
    env.close()
    return {"observations": obs, "rewards": rewards, "terminated": terminated}


def x_of(env, name):
    if name == "Ant-v4":
        return float(env.get_body_com("torso")[0])
    return float(env.data.qpos[0])


def held_step(env, name, action, d, timing):
    h = env.model.opt.timestep
    if timing == "scaled" and d > 0:
        env.model.opt.timestep = h if d == env.dt else d / env.frame_skip
        o, r, term, _, _ = env.step(action)
        env.model.opt.timestep = h
        return o, r, term
    x_before = x_of(env, name)
    env.data.ctrl[:] = action
    if d > 0:
        n = int(np.floor(d / h + 1e-9))
        rem = d - n * h
        for _ in range(n):
            mujoco.mj_step(env.model, env.data)
        if rem >= 1e-9 * h:
            env.model.opt.timestep = rem
            mujoco.mj_step(env.model, env.data)
            env.model.opt.timestep = h
    velocity = (x_of(env, name) - x_before) / d if d > 0 else 0.0
    ctrl_cost = env.control_cost(action)
    if name == "HalfCheetah-v4":
        r, term = env._forward_reward_weight * velocity - ctrl_cost, False
    elif name == "Ant-v4":
        r, term = velocity + env.healthy_reward - ctrl_cost, env.terminated
    else:
        r, term = env._forward_reward_weight * velocity + env.healthy_reward - ctrl_cost, env.terminated
    return env._get_obs(), float(r), bool(term)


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
