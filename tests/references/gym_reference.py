#!/usr/bin/env python3
"""Runs gymnasium 1.4's own MuJoCo environments on given initial states and actions.

The parity tests feed our plants and this script the same cases and compare. This is a
test tool: the product never runs Python.

Input (JSON file): [{"env": "Hopper-v4", "qpos": [...], "qvel": [...],
                     "actions": [[...], ...], "continue_after_termination": bool,
                     "gamma": [0, g1, ...] (optional), "timing": "exact" | "scaled",
                     "kwargs": {...} (optional: gymnasium.make's keyword arguments)}]

With "gamma", step i holds its action for d_i = dt + g[i+1] - g[i] (DESIGN.md section 3),
written here from the definition, independently of the Rust code:
- "scaled": the model timestep is set to d_i / frame_skip and gymnasium's own env.step
  runs, so its reward already uses dt = d_i (d_i = 0 runs it at timestep 0, with the
  velocity term 0);
- "exact": floor(d_i / h) MuJoCo steps of h, then one step of the remainder, on the env's
  model and data; the observation is the env's own _get_obs, and the reward is the env's
  formula with dt = d_i, evaluated from its own helpers.
With "protocol": "paper" (and "gamma", "tau"), the case runs the paper authors' timing
loop instead (DESIGN section 3b; their optimization_attack.py), written from their code:
period = 0.01 s; at step i, start = (i % tau + 1) * period and the timestep is
start - elapsed + gamma[i+1] / frame_skip (zo's gamma is frame_skip times the authors'
offset), or start - elapsed at each partition's last step, where elapsed resets; the
env's model.opt.timestep is set to it and gymnasium's own env.step runs (all frame_skip
substeps at that timestep). A zero timestep (below 1e-12 after the accumulation's
rounding) makes gymnasium's velocity 0/0; there the reward is the env's formula with
velocity 0, as zo defines it.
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
    kwargs.update(case.get("kwargs") or {})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # v4 deprecation notices
        env = gym.make(case["env"], **kwargs).unwrapped
    env.reset(seed=0)
    env.set_state(np.array(case["qpos"], dtype=np.float64), np.array(case["qvel"], dtype=np.float64))
    obs = [env._get_obs().tolist()]
    rewards, terminated = [], []
    gamma = case.get("gamma")
    paper = case.get("protocol") == "paper"
    elapsed = 0.0
    for i, action in enumerate(case["actions"]):
        action = np.array(action, dtype=np.float64)
        if paper:
            tau, period = case["tau"], 0.01
            start = (i % tau + 1) * period
            if (i + 1) % tau == 0:
                timestep = start - elapsed
                elapsed = 0.0
            else:
                timestep = start - elapsed + gamma[i + 1] / env.frame_skip
                elapsed += timestep
            if abs(timestep) < 1e-12:
                # A hold that is zero exactly (the offsets on opposite bounds) comes out of
                # the accumulation as +-1e-18; that is rounding, not time to integrate.
                timestep = 0.0
            env.model.opt.timestep = timestep
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # 0/0 velocity of a zero timestep
                o, r, term, _, _ = env.step(action)
            if timestep == 0.0:
                r = still_reward(env, case["env"], action)
        elif gamma is None:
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


def still_reward(env, name, action):
    """The env's reward for a step that moved nothing (velocity 0)."""
    if name == "HalfCheetah-v4":
        return -env.control_cost(action)
    return env.healthy_reward - env.control_cost(action)


def held_step(env, name, action, d, timing):
    h = env.model.opt.timestep
    if timing == "scaled":
        # A zero-length hold still runs gymnasium's frame_skip substeps, at timestep 0.
        env.model.opt.timestep = h if d == env.dt else d / env.frame_skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # 0/0 velocity of a zero timestep
            o, r, term, _, _ = env.step(action)
        env.model.opt.timestep = h
        if d == 0:
            r = still_reward(env, name, action)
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
