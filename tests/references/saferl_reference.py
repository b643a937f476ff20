#!/usr/bin/env python3
"""Runs SafeRL's own 2-D Dubins rejoin environment on given initial states and actions.

The parity tests feed our Dubins rejoin plant and this script the same cases and compare.
This is a test tool: the product never runs Python. SafeRL is not copied here: it is
imported from its source, at $SAFERL_ROOT (default: ../shared/reference/saferl beside the
repository, i.e. <repo>/../shared/reference/saferl, three folders up from this script: tests/references/).

The environment is SafeRL's DubinsRejoin (BaseEnv) built from its
configs/rejoin/rejoin_default.yaml, with the observation processor's mode switched from
"magnorm" to "rect" (the paper's setting, 8 observations), through SafeRL's own YAMLParser
(its lookup built here with importlib instead of build_lookup, which walks the whole
package). Env, platforms, dynamics, processors and managers are SafeRL's classes, unmodified.
Importing it needs: `gym` aliased to gymnasium, `ray` and `jsonlines` stubbed, the package
__init__ files bypassed (they pull in ray, rendering and RTA), and placeholder modules for
the docking processors' imports of integrators/cwhspacecraft, which this subset lacks
(those classes are used only by docking observation processors, not by this task).

Input (JSON file): [{"lead": [x, y, heading, v], "wingman": [x, y, heading, v],
                     "actions": [[rudder, throttle], ...],
                     "holds": [h0, h1, ...] (optional),
                     "integration": "RK45" | "Euler" (optional)}]
- actions are the policy's, in [-1, 1]: SafeRL clips and rescales them (rescale: true) to
  rudder in [-0.174533, 0.174533] rad/s and throttle in [-96.5, 96.5] per s.
- holds: step i lasts holds[i] seconds (default 1.0 each, the config's step_size). The env's
  step_size is set to holds[i] before env.step; SafeRL uses self.step_size for the
  platforms' integration, time_elapsed and every processor's step_size, so this is a step
  held for h seconds. A hold of 0 leaves the state unchanged (solve_ivp over (0, 0)
  returns y0; Euler adds 0).
- integration overrides the wingman's integration_method (config: RK45, scipy solve_ivp
  with default tolerances). The lead has none in the config, so it is always Euler (with
  zero control: straight, constant speed, which Euler integrates exactly).
The initial state is put in the way SafeRL's own initializers put theirs: the env's
initializers are replaced by SafeRL's PassThroughInitializer (lead, wingman, rejoin
region, in config order), then SafeRL's BaseEnv.reset runs (platform resets, rejoin region
update, sim_state/status/reward/observation resets, initial observation). `--self-check`
verifies that this reproduces, bit for bit, the trajectory of a state drawn by an
ordinary env.reset().
The episode runs until done (success or failure) or the actions run out.

Output (JSON file): [{"observations": [[8 floats], ...]  # initial observation first
                      "rewards": [...], "done": [bool], "failure": [false | "crash" |
                      "timeout" | "distance" | ...], "success": [bool],
                      "lead": [[x, y, heading, v], ...], "wingman": [[...], ...],
                      "time_elapsed": [...]   # lead/wingman/time after each step
                      "steps": N}]
SafeRL behaviour seen through this script (measured with scipy 1.15.3):
- observations: rect, divided by [1000]*4 + [400]*4 and clipped to [-1, 1], so relative
  positions beyond 1000 read +-1; rotation leaves ~1e-17 where 0 is exact.
- success when rejoin_time > 20 (21 steps of 1 s in the region); that step's success reward
  is 1 + (1 - time_elapsed / 1000). Timeout when time_elapsed > 1000: step 1001 at 1 s.
- crash (lead distance < 100) is checked only at step ends: a head-on pass from 150 at 1 s
  steps jumps through without a crash.
- RK45 (rtol 1e-3, atol 1e-6): a 1 s step is usually 2 internal steps, 14 dx calls; when the
  speed crosses v_min/v_max inside a step, dx's throttle cut-off is a kink: tens of calls, and
  position/speed off the exact saturating solution by units (before the post-step clamp).
Usage: saferl_reference.py CASES.json OUT.json
       saferl_reference.py --self-check       (exits 0 if re-injection is exact, 1 if not)
"""
import copy
import importlib
import json
import os
import sys
import types
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SAFERL_ROOT = os.path.abspath(
    os.environ.get("SAFERL_ROOT", os.path.join(HERE, "..", "..", "..", "shared", "reference", "saferl")))
CONFIG = os.path.join(SAFERL_ROOT, "configs", "rejoin", "rejoin_default.yaml")

# Packages whose __init__ is bypassed: registered as bare package modules with __path__.
# saferl.environment.tasks.processor is not among them: its __init__ only imports its own
# submodules and defines the names (ObservationProcessor, ...) the task's modules import.
_BYPASSED = [
    "saferl",
    "saferl.environment",
    "saferl.environment.models",
    "saferl.environment.tasks",
    "saferl.aerospace",
    "saferl.aerospace.models",
    "saferl.aerospace.models.dubins",
    "saferl.aerospace.tasks",
    "saferl.aerospace.tasks.rejoin",
    "saferl.aerospace.tasks.docking",
]
# Modules the docking processors import that this SafeRL subset does not have; their classes
# only serve isinstance checks in the docking observation processors.
_ABSENT = {
    "saferl.aerospace.models.integrators.integrator_1d": ["Integrator1d"],
    "saferl.aerospace.models.integrators.integrator_3d": ["Integrator3d"],
    "saferl.aerospace.models.cwhspacecraft.platforms":
        ["CWHSpacecraft2d", "CWHSpacecraft3d", "CWHSpacecraftOriented2d"],
}

_loaded = None


def _module(name, path=None):
    m = types.ModuleType(name)
    if path is not None:
        m.__path__ = [path]
        m.__file__ = os.path.join(path, "__init__.py")
    sys.modules[name] = m
    parent, _, child = name.rpartition(".")
    if parent and parent in sys.modules:
        setattr(sys.modules[parent], child, m)
    return m


def load_saferl():
    """Makes SafeRL importable (once) and returns its parsed rejoin config and a few classes."""
    global _loaded
    if _loaded is not None:
        return _loaded
    if not os.path.isdir(os.path.join(SAFERL_ROOT, "saferl")):
        sys.exit(f"SafeRL source not found at {SAFERL_ROOT} (set SAFERL_ROOT)")
    import gymnasium
    import gymnasium.spaces
    sys.modules["gym"] = gymnasium  # SafeRL's `import gym` / `gym.spaces`: gymnasium's API here
    sys.modules["gym.spaces"] = gymnasium.spaces
    for name in ("ray", "jsonlines"):
        if name not in sys.modules:
            _module(name)
    if "ray.tune" not in sys.modules:  # saferl.environment.utils: `from ray import tune`
        _module("ray.tune")
    for name in _BYPASSED:
        _module(name, os.path.join(SAFERL_ROOT, *name.split(".")))
    for name, classes in _ABSENT.items():
        pkg = name.rpartition(".")[0]
        if pkg not in sys.modules:
            _module(pkg).__path__ = []  # a package with nothing more to find in it
        m = _module(name)
        for c in classes:
            setattr(m, c, type(c, (), {"__module__": name}))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        utils = importlib.import_module("saferl.environment.utils")
        initializers = importlib.import_module("saferl.environment.tasks.initializers")
        import yaml
        with open(CONFIG) as f:
            raw = yaml.safe_load(f)
        lookup = {}
        for s in _class_strings(raw):
            mod, _, cls = s.rpartition(".")
            lookup[s] = getattr(importlib.import_module(mod), cls)
        config = utils.YAMLParser(yaml_file=CONFIG, lookup=lookup).parse_env()
    n = 0
    for p in config["env_config"]["observation"]:
        if p["name"] == "observation_processor":
            assert p["config"]["mode"] == "magnorm"
            p["config"]["mode"] = "rect"
            n += 1
    assert n == 1
    _loaded = {"config": config, "PassThroughInitializer": initializers.PassThroughInitializer}
    return _loaded


def _class_strings(item):
    if isinstance(item, dict):
        for v in item.values():
            yield from _class_strings(v)
    elif isinstance(item, list):
        for v in item:
            yield from _class_strings(v)
    elif isinstance(item, str) and item.startswith("saferl."):
        yield item


def make_env(integration=None):
    """A fresh SafeRL DubinsRejoin built as SafeRL builds it (config['env'](config['env_config']))."""
    config = copy.deepcopy(load_saferl()["config"])
    if integration is not None:
        assert integration in ("RK45", "Euler"), integration
        for obj in config["env_config"]["env_objs"]:
            if obj["name"] == "wingman":
                obj["config"]["integration_method"] = integration
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium Box precision notices
        return config["env"](config["env_config"])


def reset_to(env, lead, wingman):
    """BaseEnv.reset with SafeRL's PassThroughInitializer putting the given states in."""
    pti = load_saferl()["PassThroughInitializer"]
    objs = env.env_objs
    keys = ("x", "y", "heading", "v")
    saved = env.initializers
    env.initializers = [
        pti(objs["lead"], {k: float(v) for k, v in zip(keys, lead)}),
        pti(objs["wingman"], {k: float(v) for k, v in zip(keys, wingman)}),
        pti(objs["rejoin_region"], {}),  # {} is not None: reset() -> update() from the lead
    ]
    assert [i.env_obj for i in saved] == [objs[k] for k in ("lead", "wingman", "rejoin_region")]
    try:
        return env.reset()
    finally:
        env.initializers = saved


def rollout(env, obs0, actions, holds=None):
    """Steps env from obs0; actions is a list, or a function obs -> action (self-check)."""
    out = {"observations": [np.asarray(obs0, dtype=np.float64).tolist()], "rewards": [],
           "done": [], "failure": [], "success": [], "lead": [], "wingman": [],
           "time_elapsed": []}
    taken = []
    n = len(holds) if callable(actions) else len(actions)
    for i in range(n):
        a = actions(out["observations"][-1]) if callable(actions) else actions[i]
        taken.append([float(a[0]), float(a[1])])
        env.step_size = 1.0 if holds is None else float(holds[i])
        obs, reward, done, info = env.step(taken[-1])
        out["observations"].append(np.asarray(obs, dtype=np.float64).tolist())
        out["rewards"].append(float(reward))
        out["done"].append(bool(done))
        failure = env.status["failure"]
        out["failure"].append(failure if isinstance(failure, str) else bool(failure))
        out["success"].append(bool(env.status["success"]))
        out["lead"].append(env.env_objs["lead"].state.vector.tolist())
        out["wingman"].append(env.env_objs["wingman"].state.vector.tolist())
        out["time_elapsed"].append(float(env.time_elapsed))
        if done:
            break
    out["steps"] = len(out["rewards"])
    return out, taken


def run(case):
    env = make_env(case.get("integration"))
    env.seed(0)
    obs0 = reset_to(env, case["lead"], case["wingman"])
    holds = case.get("holds")
    if holds is not None:
        assert len(holds) >= len(case["actions"]), "holds shorter than actions"
    return rollout(env, obs0, case["actions"], holds)[0]


def _pursuit(obs):
    """A crude chaser for the self-check: turn toward the rejoin region, match the lead's speed
    near it (rect observation: [lead rel 2, region rel 2, own vel 2, lead vel 2] / 1000|400,
    in the wingman's frame), so that episodes go through the rejoin statuses and rewards."""
    rx, ry = obs[2], obs[3]
    bearing = np.arctan2(ry, rx)
    dist = np.hypot(rx, ry) * 1000.0
    v_own = np.hypot(obs[4], obs[5]) * 400.0
    v_lead = np.hypot(obs[6], obs[7]) * 400.0
    v_want = v_lead + np.clip((dist - 50.0) * 0.2, -60.0, 120.0)
    return [float(np.clip(bearing * 4.0, -1, 1)), float(np.clip((v_want - v_own) / 50.0, -1, 1))]


def self_check():
    """An ordinary env.reset() (random draw) vs. re-injecting that drawn state: same rollout."""
    ok = True
    for seed in range(8):
        integration = "Euler" if seed % 4 == 3 else None
        rng = np.random.default_rng(100 + seed)
        n = 1100 if seed < 4 else 300
        holds = None if seed % 2 == 0 else rng.choice([0.0, 0.25, 0.5, 1.0, 2.0], size=n).tolist()
        policy = _pursuit if seed < 4 else rng.uniform(-1.2, 1.2, size=(n, 2)).tolist()
        env_a = make_env(integration)
        env_a.seed(seed)
        obs_a = env_a.reset()
        lead = env_a.env_objs["lead"].state.vector.tolist()
        wingman = env_a.env_objs["wingman"].state.vector.tolist()
        region_a = env_a.env_objs["rejoin_region"].position.tolist()
        a, actions = rollout(env_a, obs_a, policy, holds or [1.0] * n)
        # into a fresh env, drawn from another seed, and into the same env after its rollout
        env_b = make_env(integration)
        env_b.seed(seed + 1000)
        env_b.reset()
        for env in (env_b, env_a):
            obs_b = reset_to(env, lead, wingman)
            same_region = env.env_objs["rejoin_region"].position.tolist() == region_a
            b = rollout(env, obs_b, actions, holds)[0]
            if a != b or not same_region:
                ok = False
                print(f"seed {seed}: re-injected rollout differs", file=sys.stderr)
        # the comparison is sensitive: 1e-6 off the wingman's x changes the rollout (one ulp
        # may not: it can round away in the first step's sum)
        env_c = make_env(integration)
        obs_c = reset_to(env_c, lead, [wingman[0] + 1e-6] + wingman[1:])
        if rollout(env_c, obs_c, actions, holds)[0] == a:
            ok = False
            print(f"seed {seed}: a 1e-6 change went unnoticed", file=sys.stderr)
        end = a["failure"][-1] or ("success" if a["success"][-1] else "running")
        print(f"seed {seed} ({integration or 'RK45'}, {'pursuit' if seed < 4 else 'random'}, "
              f"holds {'varied' if holds else '1 s'}): {a['steps']} steps, "
              f"t={a['time_elapsed'][-1]}, return {sum(a['rewards']):.4f}, end {end}", file=sys.stderr)
    print("self-check " + ("passed" if ok else "FAILED"), file=sys.stderr)
    return ok


def main():
    if sys.argv[1:] == ["--self-check"]:
        sys.exit(0 if self_check() else 1)
    if len(sys.argv) != 3:
        sys.exit("usage: saferl_reference.py CASES.json OUT.json | --self-check")
    with open(sys.argv[1]) as f:
        cases = json.load(f)
    out = [run(c) for c in cases]
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
