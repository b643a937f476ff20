#!/usr/bin/env python3
"""Make the Stable-Baselines3 test fixtures that `zo import-sb3` is tested against.

What it makes, in tools/zo/tests/fixtures/sb3/ (or --out DIR):

  ppo.zip  a2c.zip  sac.zip  td3.zip   one tiny model per algorithm, saved with SB3's own
                                       `model.save()`: MlpPolicy, net_arch [32, 32] (SAC/TD3:
                                       pi [32, 32], qf [16, 16]), default activations
                                       (Tanh for PPO/A2C, ReLU for SAC/TD3),
                                       trained for a few thousand steps on gymnasium's
                                       `Hopper-v4` (11-dim obs, 3-dim action in [-1, 1]),
                                       seeds fixed.
  ppo_vecnormalize.zip / .pkl          PPO trained under VecNormalize(norm_obs=True,
                                       norm_reward=True); the .pkl is `VecNormalize.save()`.
  {name}.json                          observations and SB3's
                                       `model.predict(obs, deterministic=True)` actions:
                                       {"algo", "env", "sb3_version", "torch_version",
                                        "observations": [[...]], "actions": [[...]],
                                        "policy_kwargs", "notes", ...}.
                                       The observations are the same 50 for every model:
                                       40 from a seeded random-action rollout of Hopper-v4
                                       plus 10 far-out ones (zeros, 5x and 10x an observation,
                                       +-20 and +-40 spikes, +-15 alternating, a ramp).
                                       Observations are the RAW float64 env observations;
                                       for ppo_vecnormalize the action is
                                       `model.predict(vec_env.normalize_obs(obs))`, and the
                                       normalized float32 observations are recorded too
                                       ("normalized_observations"). Actions are float32 as
                                       SB3 returns them, written with float() (exact).

Every run ends with a torch-free check (also runnable alone with --verify): it reads each
zip with `zipfile` and a restricted unpickler (only OrderedDict, torch._utils._rebuild_tensor_v2
and torch.*Storage are allowed: the same subset the Rust importer has to understand), reads
vecnormalize.pkl with a restricted unpickler that maps SB3/gymnasium classes to inert stubs,
redoes each deterministic forward pass in numpy float32 and compares with the recorded
predict() actions (max abs error must be <= 1e-6).

How to run it (a dev-only tool: CI never runs it, CI has no torch; the fixtures it writes
are committed, so nobody needs to run it unless the fixtures must change):

    python3 -m venv /work/sb3-venv            # anywhere outside the repo; Python 3.11
    P=/work/sb3-venv/bin/pip
    # PyPI's Linux torch wheel is the CUDA build; it does not import without the
    # nvidia-* wheels (libcudart is linked), so take its full dependency set (~5 GB).
    $P install torch==2.9.1
    $P install .deps/wheels/gymnasium-1.4.0-py3-none-any.whl \
               .deps/wheels/mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl \
               imageio packaging stable-baselines3==2.9.2
    /work/sb3-venv/bin/python tools/dev/make_sb3_fixtures.py            # train, write, verify
    /work/sb3-venv/bin/python tools/dev/make_sb3_fixtures.py --verify   # check only (numpy only)

(.deps/wheels comes from tools/scripts/setup.sh.) Training all five takes about 30 s on two CPU cores;
the fixtures are reproducible on the same versions but need not be bit-identical elsewhere.

--tutorial: the README tutorial's "your own" SB3 controller, in docs/tutorial/ (or --out DIR):

  ppo_hopper.zip   PPO("MlpPolicy", gymnasium.make("Hopper-v4"), seed=0,
                   policy_kwargs=dict(net_arch=[64, 64])): default Tanh, no VecNormalize,
                   SB3's PPO defaults otherwise (n_steps 2048, batch 64, 10 epochs, gamma 0.99,
                   lr 3e-4; --tutorial-hparams zoo takes rl-zoo's Hopper numbers instead: they
                   train worse without its VecNormalize, 578 vs 2285 by 300k steps here).
                   Up to 1.5M steps (--tutorial-steps) or 25 min (--tutorial-minutes); every 50k
                   steps the policy is evaluated, one episode per seed 0..4 (env.reset(seed=s),
                   predict(deterministic=True)), and the best checkpoint is model.save()d as is
                   (optimizer state included, ~155 KB).
  ppo_hopper.json  {sb3_version, torch_version, ..., hyperparameters, timesteps (of the best
                   checkpoint), eval_mean, eval_std, eval_returns (per seed), checkpoints (every
                   evaluation), observations (the first 20 of the saved policy's deterministic
                   seed-0 rollout, raw float64), actions (predict(obs, deterministic=True), f32)}.

    OMP_NUM_THREADS=1 /work/sb3-venv/bin/python tools/dev/make_sb3_fixtures.py --tutorial
    /work/sb3-venv/bin/python tools/dev/make_sb3_fixtures.py --tutorial --verify   # numpy only

Here (one CPU thread, torch 2.9.1, SB3 2.9.2, gymnasium 1.4.0, mujoco 3.17.0) it ran the full
1.5M steps in 1129 s (~19 min, evaluations included, ~1330 steps/s); the best checkpoint is at
1.4M steps with eval 3581.8 +- 10.5 (per seed 3584.7, 3586.6, 3597.2, 3573.5, 3567.2, all five
episodes the full 1000 steps). Evaluations swing a lot between checkpoints (e.g. 3525 at 700k,
127 at 550k, 1592 at 1.3M), hence keep-the-best. Seeded and single-threaded, a rerun on the same
versions reproduced a pilot run's evaluations exactly. Ends with the same torch-free forward pass
check as the fixtures (max |numpy f32 - predict| 1.8e-7 here).

Tolerance: torch computes in float32 with MKL's summation order, so a reimplementation lands
within rounding, not bit-exact: numpy f32, numpy f64 and a naive sequential f32 loop all stay
under 1e-6 of the recorded actions here (worst: SAC on the far-out inputs, ~8e-7 in f32,
~4e-7 in f64).
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import os
import pickle
import sys
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

ENV_ID = "Hopper-v4"
SEED = 0
OBS_SEED = 12345
NET_ARCH = [32, 32]
N_ROLLOUT_OBS = 40
TOL = 1e-6

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "tools" / "zo" / "tests" / "fixtures" / "sb3"

# SAC/TD3 keep three critic copies' worth of weights and Adam state in the zip, so their
# critics get [16, 16] to keep each zip under ~100 KB; the actors are [32, 32] throughout.
OFF_POLICY_ARCH = dict(pi=[32, 32], qf=[16, 16])

# name -> (algo, total_timesteps, policy_kwargs, extra constructor kwargs)
MODELS = {
    "ppo": ("PPO", 4096, dict(net_arch=NET_ARCH), dict(n_steps=512, batch_size=64, n_epochs=4)),
    "a2c": ("A2C", 4000, dict(net_arch=NET_ARCH), dict()),
    "sac": ("SAC", 2500, dict(net_arch=OFF_POLICY_ARCH), dict(learning_starts=500, buffer_size=5000, batch_size=64)),
    "td3": ("TD3", 2500, dict(net_arch=OFF_POLICY_ARCH), dict(learning_starts=500, buffer_size=5000, batch_size=64)),
    "ppo_vecnormalize": ("PPO", 4096, dict(net_arch=NET_ARCH), dict(n_steps=512, batch_size=64, n_epochs=4)),
}

# SB3's default activation per algorithm when policy_kwargs has no activation_fn:
# ActorCriticPolicy.__init__ (common/policies.py) activation_fn=nn.Tanh for PPO/A2C;
# sac/policies.py Actor/SACPolicy and td3/policies.py Actor/TD3Policy activation_fn=nn.ReLU.
DEFAULT_ACTIVATION = {"PPO": "tanh", "A2C": "tanh", "SAC": "relu", "TD3": "relu"}


# --------------------------------------------------------------------------------------
# Observations
# --------------------------------------------------------------------------------------



def library_versions(sb3, torch, gym, mujoco):
    """The versions a fixture was made with, recorded beside it."""
    return {
        "sb3_version": sb3.__version__,
        "torch_version": torch.__version__,
        "gymnasium_version": gym.__version__,
        "mujoco_version": mujoco.__version__,
        "numpy_version": np.__version__,
    }

def sample_observations() -> np.ndarray:
    """40 observations from a seeded random-action rollout plus 10 far-out ones (float64)."""
    import gymnasium as gym

    env = gym.make(ENV_ID)
    env.action_space.seed(OBS_SEED)
    obs, _ = env.reset(seed=OBS_SEED)
    out = []
    step = 0
    episode = 0
    while len(out) < N_ROLLOUT_OBS:
        if step % 3 == 0:
            out.append(np.array(obs, dtype=np.float64))
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        step += 1
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=OBS_SEED + episode)
    env.close()
    base = out[5]
    n = base.shape[0]
    spike = np.zeros(n)
    spike[5] = 40.0
    alternating = np.where(np.arange(n) % 2 == 0, 15.0, -15.0)
    # Far enough out to saturate tanh layers, clip PPO/A2C actions and hit VecNormalize's
    # clip_obs, but not so far that float32 rounding of the big ReLU activations in SAC/TD3
    # (where summation order matters) eats the 1e-6 tolerance.
    far = [
        np.zeros(n),
        base * 5.0,
        base * 10.0,
        np.full(n, 20.0),
        np.full(n, -20.0),
        spike,
        -spike,
        base + alternating,
        np.linspace(-40.0, 40.0, n),
        base + np.r_[np.zeros(5), np.full(n - 5, 10.0)],  # all velocities +10
    ]
    return np.array(out + far, dtype=np.float64)


# --------------------------------------------------------------------------------------
# Training (needs torch + stable-baselines3)
# --------------------------------------------------------------------------------------


def train_and_write(out: Path) -> None:
    import gymnasium as gym
    import mujoco
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3 import A2C, PPO, SAC, TD3
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    algos = {"PPO": PPO, "A2C": A2C, "SAC": SAC, "TD3": TD3}
    out.mkdir(parents=True, exist_ok=True)
    observations = sample_observations()
    n_far = len(observations) - N_ROLLOUT_OBS

    for name, (algo, steps, policy_kwargs, kwargs) in MODELS.items():
        print(f"training {name} ({algo}, {steps} steps)", flush=True)
        vec_env = None
        if name == "ppo_vecnormalize":
            venv = DummyVecEnv([lambda: gym.make(ENV_ID)])
            vec_env = VecNormalize(venv, norm_obs=True, norm_reward=True)
            env = vec_env
        else:
            env = gym.make(ENV_ID)
        model = algos[algo]("MlpPolicy", env, seed=SEED, policy_kwargs=json.loads(json.dumps(policy_kwargs)), verbose=0, device="cpu", **kwargs)
        model.learn(total_timesteps=steps)
        model.save(out / f"{name}.zip")

        extra = {}
        if vec_env is not None:
            # saved the way a user saves it right after learn() (training=True inside);
            # then frozen for inference: normalize_obs() uses the stats, never updates them
            vec_env.save(str(out / f"{name}.pkl"))
            vec_env.training = False
            normalized = [vec_env.normalize_obs(o) for o in observations]
            actions = [model.predict(no, deterministic=True)[0] for no in normalized]
            extra["normalized_observations"] = [[float(v) for v in no] for no in normalized]
            extra["vecnormalize"] = {
                "clip_obs": float(vec_env.clip_obs),
                "epsilon": float(vec_env.epsilon),
                "obs_rms_mean": [float(v) for v in vec_env.obs_rms.mean],
                "obs_rms_var": [float(v) for v in vec_env.obs_rms.var],
                "obs_rms_count": float(vec_env.obs_rms.count),
            }
        else:
            actions = [model.predict(o, deterministic=True)[0] for o in observations]
        for a in actions:
            assert a.dtype == np.float32 and a.shape == (3,), (a.dtype, a.shape)

        space = model.action_space
        low, high = space.low, space.high
        clipped = int(sum(int(np.sum((a <= low) | (a >= high))) for a in actions))
        act = DEFAULT_ACTIVATION[algo]
        if algo in ("PPO", "A2C"):
            fwd = (
                f"x=float32(obs); per hidden layer x={act}(W x+b) (mlp_extractor.policy_net); "
                "a=action_net(x); predict clips a to [low, high]"
            )
        elif algo == "SAC":
            fwd = (
                "x=float32(obs); per hidden layer x=relu(W x+b) (actor.latent_pi); a=tanh(actor.mu(x)); "
                "predict returns low+0.5*(a+1)*(high-low)"
            )
        else:
            fwd = (
                "x=float32(obs); actor.mu = Linear,ReLU,Linear,ReLU,Linear,Tanh; "
                "predict returns low+0.5*(a+1)*(high-low)"
            )
        notes = (
            f"{algo} MlpPolicy net_arch {policy_kwargs['net_arch']}, default activation ({act}), trained {steps} steps "
            f"on {ENV_ID} with seed {SEED}. Observations: {N_ROLLOUT_OBS} from a random-action rollout "
            f"(env.reset(seed={OBS_SEED}+episode), action_space.seed({OBS_SEED}), every 3rd step), "
            f"then {n_far} far-out ones. Actions: model.predict(obs, deterministic=True), one obs per "
            f"call, float32 as returned. Deterministic forward: {fwd}. "
            f"{clipped} action components lie on the bounds."
        )
        if vec_env is not None:
            notes += (
                " Trained under VecNormalize(norm_obs=True, norm_reward=True, clip_obs=10, epsilon=1e-8); "
                "action = predict(vec_env.normalize_obs(obs)) with training=False, where "
                "normalize_obs = float32(clip((obs-mean)/sqrt(var+epsilon), -clip_obs, clip_obs)) "
                "computed in float64. 'observations' are RAW; 'normalized_observations' are what "
                "predict() saw."
            )
        record = {
            "algo": algo,
            "env": ENV_ID,
            **library_versions(sb3, torch, gym, mujoco),
            "seed": SEED,
            "total_timesteps": steps,
            "policy_kwargs": policy_kwargs,
            "activation_fn": act,
            "action_space": {"low": [float(v) for v in low], "high": [float(v) for v in high]},
            "n_far_out": n_far,
            "observations": [[float(v) for v in o] for o in observations],
            "actions": [[float(v) for v in a] for a in actions],
            **extra,
            "notes": notes,
        }
        with open(out / f"{name}.json", "w") as f:
            json.dump(record, f, indent=1)
            f.write("\n")
        if hasattr(env, "close"):
            env.close()


# --------------------------------------------------------------------------------------
# Torch-free readers (what the Rust importer reimplements)
# --------------------------------------------------------------------------------------

_TORCH_STORAGE_DTYPES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "ShortStorage": np.int16,
    "CharStorage": np.int8,
    "ByteStorage": np.uint8,
    "BoolStorage": np.bool_,
}


class _StorageType:
    def __init__(self, name: str):
        self.name = name
        self.dtype = _TORCH_STORAGE_DTYPES[name]


def _rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad, backward_hooks, metadata=None):
    itemsize = storage.dtype.itemsize
    view = np.lib.stride_tricks.as_strided(
        storage[storage_offset:], shape=tuple(size), strides=tuple(s * itemsize for s in stride)
    )
    return np.array(view, copy=True)


class _StateDictUnpickler(pickle.Unpickler):
    """Reads a torch.save()d state_dict's data.pkl without torch."""

    def __init__(self, data: bytes, zf: zipfile.ZipFile, prefix: str, little: bool):
        super().__init__(io.BytesIO(data))
        self.zf, self.prefix, self.little = zf, prefix, little

    def find_class(self, module, name):
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if module == "torch" and name in _TORCH_STORAGE_DTYPES:
            return _StorageType(name)
        raise pickle.UnpicklingError(f"refusing global {module}.{name}")

    def persistent_load(self, pid):
        kind, storage_type, key, location, numel = pid
        assert kind == "storage" and location == "cpu", pid
        raw = self.zf.read(f"{self.prefix}data/{key}")
        dt = np.dtype(storage_type.dtype).newbyteorder("<" if self.little else ">")
        arr = np.frombuffer(raw, dtype=dt)
        assert arr.size == numel, (arr.size, numel)
        return arr


def read_torch_state_dict(pth: bytes) -> OrderedDict:
    zf = zipfile.ZipFile(io.BytesIO(pth))
    pkl = [n for n in zf.namelist() if n.endswith("/data.pkl")]
    assert len(pkl) == 1, zf.namelist()
    prefix = pkl[0][: -len("data.pkl")]
    names = set(zf.namelist())
    little = True
    if f"{prefix}byteorder" in names:
        little = zf.read(f"{prefix}byteorder") == b"little"
    return _StateDictUnpickler(zf.read(pkl[0]), zf, prefix, little).load()


class _Stub:
    """An inert stand-in for a Python class: BUILD just fills __dict__."""

    _qualname = "?"

    def __setstate__(self, state):
        if isinstance(state, dict):
            self.__dict__.update(state)
        else:
            self.state = state

    def __repr__(self):
        return f"<stub {self._qualname}>"


_STUBS: dict = {}


def _stub_class(module: str, name: str):
    key = (module, name)
    if key not in _STUBS:
        _STUBS[key] = type(name, (_Stub,), {"_qualname": f"{module}.{name}"})
    return _STUBS[key]


def _stub_call(module: str, name: str):
    def f(*args, **kwargs):
        obj = _stub_class(module, name)()
        obj.args = args
        return obj

    return f


class _DataUnpickler(pickle.Unpickler):
    """Reads vecnormalize.pkl / the cloudpickled spaces with numpy allowed and SB3/gymnasium stubbed."""

    # numpy's own data-only constructors (numpy 2 writes numpy._core.*, numpy 1 numpy.core.*):
    # protocol <= 4 arrays are _reconstruct(ndarray, (0,), b'b') + BUILD (1, shape, dtype,
    # fortran, raw bytes); protocol 5 (cloudpickle) arrays are _frombuffer(bytearray, dtype,
    # shape, order); numpy scalars are scalar(dtype, raw bytes).
    NUMPY_OK = {
        (mod, name)
        for core in ("numpy._core", "numpy.core")
        for mod, name in ((f"{core}.multiarray", "_reconstruct"), (f"{core}.multiarray", "scalar"), (f"{core}.numeric", "_frombuffer"))
    } | {("numpy", "ndarray"), ("numpy", "dtype")}
    STUB_CLASSES = (
        "stable_baselines3.common.vec_env.vec_normalize",
        "stable_baselines3.common.running_mean_std",
        "gymnasium.spaces.box",
    )
    seen: set

    def find_class(self, module, name):
        self.seen.add(f"{module}.{name}")
        if (module, name) in self.NUMPY_OK:
            return getattr(__import__(module, fromlist=[name]), name)
        if module in self.STUB_CLASSES:
            return _stub_class(module, name)
        if module.startswith("numpy.random"):  # the spaces' seeded Generator: inert stubs
            return _stub_call(module, name)
        raise pickle.UnpicklingError(f"refusing global {module}.{name}")


def safe_unpickle(data: bytes):
    u = _DataUnpickler(io.BytesIO(data))
    u.seen = set()
    return u.load(), sorted(u.seen)


# --------------------------------------------------------------------------------------
# numpy forward passes
# --------------------------------------------------------------------------------------


def _act(name: str, x):
    return np.tanh(x) if name == "tanh" else np.maximum(x, np.float32(0))


def _linear(sd, prefix, x):
    return x @ sd[prefix + ".weight"].T + sd[prefix + ".bias"]


def _layer_indices(sd, prefix):
    return sorted({int(k[len(prefix) :].split(".")[0]) for k in sd if k.startswith(prefix) and k.endswith(".weight")})


def forward(algo: str, sd, obs32, low, high, activation: str):
    x = obs32
    if algo in ("PPO", "A2C"):
        for i in _layer_indices(sd, "mlp_extractor.policy_net."):
            x = _act(activation, _linear(sd, f"mlp_extractor.policy_net.{i}", x))
        a = _linear(sd, "action_net", x)
        return np.clip(a, low, high)
    if algo == "SAC":
        for i in _layer_indices(sd, "actor.latent_pi."):
            x = _act(activation, _linear(sd, f"actor.latent_pi.{i}", x))
        a = np.tanh(_linear(sd, "actor.mu", x))
    elif algo == "TD3":
        idx = _layer_indices(sd, "actor.mu.")
        for j, i in enumerate(idx):
            x = _linear(sd, f"actor.mu.{i}", x)
            x = _act(activation, x) if j < len(idx) - 1 else np.tanh(x)
        a = x
    else:
        raise ValueError(algo)
    return low + (np.float32(0.5) * (a + np.float32(1.0)) * (high - low))


def verify(out: Path) -> bool:
    ok = True
    for name in MODELS:
        zpath, jpath = out / f"{name}.zip", out / f"{name}.json"
        rec = json.loads(jpath.read_text())
        with zipfile.ZipFile(zpath) as z:
            members = z.namelist()
            data = json.loads(z.read("data"))
            sd = read_torch_state_dict(z.read("policy.pth"))
        algo = rec["algo"]
        # action bounds: unpickle the cloudpickled Box with the restricted unpickler ...
        space, globals_used = safe_unpickle(base64.b64decode(data["action_space"][":serialized:"]))
        low = np.asarray(space.low, dtype=np.float32)
        high = np.asarray(space.high, dtype=np.float32)
        # ... and cross-check the readable str(ndarray) fields SB3 writes beside it
        for key, arr in (("low", low), ("high", high)):
            readable = np.array(data["action_space"][key].strip("[]").split(), dtype=np.float32)
            assert np.array_equal(readable, arr), (key, data["action_space"][key], arr)
        assert list(low) == rec["action_space"]["low"] and list(high) == rec["action_space"]["high"]
        obs = np.asarray(rec["observations"], dtype=np.float64)
        if name == "ppo_vecnormalize":
            vn, vn_globals = safe_unpickle((out / f"{name}.pkl").read_bytes())
            rms = vn.obs_rms
            norm = np.clip((obs - rms.mean) / np.sqrt(rms.var + vn.epsilon), -vn.clip_obs, vn.clip_obs).astype(np.float32)
            nerr = float(np.max(np.abs(norm - np.asarray(rec["normalized_observations"], dtype=np.float32))))
            print(f"  {name}.pkl globals: {vn_globals}; normalize max err {nerr:.3g}")
            ok &= nerr == 0.0
            x32 = norm
        else:
            x32 = obs.astype(np.float32)
        activation = rec["activation_fn"]
        # policy_kwargs is plain JSON unless something in it is not (A2C adds optimizer_class=
        # RMSprop, so its policy_kwargs is a cloudpickled dict whose first-level items are copied
        # beside ":serialized:", non-JSON ones as str()). No fixture sets activation_fn, so the
        # algorithm's default applies.
        pk = data.get("policy_kwargs", {})
        assert "activation_fn" not in pk and pk["net_arch"] == rec["policy_kwargs"]["net_arch"], pk
        want = np.asarray(rec["actions"], dtype=np.float64)
        acts = np.stack([forward(algo, sd, x, low, high, activation) for x in x32])
        assert acts.dtype == np.float32
        err = float(np.max(np.abs(acts.astype(np.float64) - want)))
        # the same math in float64 (weights and the float32 input widened): a reader that
        # computes in f64 must land within TOL too
        sd64 = {k: v.astype(np.float64) for k, v in sd.items()}
        acts64 = np.stack(
            [forward(algo, sd64, x.astype(np.float64), low.astype(np.float64), high.astype(np.float64), activation) for x in x32]
        )
        err64 = float(np.max(np.abs(acts64 - want)))
        good = err <= TOL and err64 <= TOL
        ok &= good
        shapes = ", ".join(f"{k}{list(v.shape)}" for k, v in sd.items())
        print(f"{'ok  ' if good else 'FAIL'} {name}: {algo}, max |numpy f32 - predict| = {err:.3g}, "
              f"f64: {err64:.3g}, {zpath.stat().st_size} bytes, members {members}")
        print(f"  action_space globals: {globals_used}")
        print(f"  policy.pth: {shapes}")
    return ok


# --------------------------------------------------------------------------------------
# --tutorial: a reasonably good PPO Hopper controller for the README tutorial
# --------------------------------------------------------------------------------------

TUTORIAL_OUT = REPO / "docs" / "tutorial"
TUTORIAL_NAME = "ppo_hopper"
TUTORIAL_NET_ARCH = [64, 64]
TUTORIAL_CHECKPOINT_EVERY = 50_000
TUTORIAL_EVAL_SEEDS = (0, 1, 2, 3, 4)
TUTORIAL_N_OBS = 20
TUTORIAL_STEPS = 1_500_000
TUTORIAL_MINUTES = 25.0
TUTORIAL_HPARAMS = "sb3"
# rl-zoo's Hopper PPO numbers (without its VecNormalize / ReLU / [256, 256] / log_std_init);
# --tutorial-hparams zoo picks them, the default is SB3's own PPO defaults.
ZOO_HOPPER_PPO = dict(
    n_steps=512, batch_size=32, gamma=0.999, learning_rate=9.80828e-05, ent_coef=0.00229519,
    clip_range=0.2, n_epochs=5, gae_lambda=0.99, max_grad_norm=0.7, vf_coef=0.835671,
)


def evaluate_policy_seeds(model, seeds=TUTORIAL_EVAL_SEEDS) -> list:
    """One episode per seed: env.reset(seed=s), predict(deterministic=True) until done."""
    import gymnasium as gym

    env = gym.make(ENV_ID)
    returns = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def train_tutorial(out: Path, total_timesteps: int, hparams: str, max_minutes: float) -> None:
    import time

    import gymnasium as gym
    import mujoco
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    zpath, jpath = out / f"{TUTORIAL_NAME}.zip", out / f"{TUTORIAL_NAME}.json"
    kwargs = dict(ZOO_HOPPER_PPO) if hparams == "zoo" else {}
    policy_kwargs = dict(net_arch=TUTORIAL_NET_ARCH)
    t0 = time.time()
    history = []
    best = {"mean": -np.inf}

    class Checkpoints(BaseCallback):
        """Every TUTORIAL_CHECKPOINT_EVERY steps: evaluate on seeds 0..4, keep (save) the best."""

        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n % TUTORIAL_CHECKPOINT_EVERY == 0:
                rets = evaluate_policy_seeds(self.model)
                mean, std = float(np.mean(rets)), float(np.std(rets))
                history.append({"timesteps": n, "eval_mean": mean, "eval_std": std, "wall_s": round(time.time() - t0, 1)})
                mark = ""
                if mean > best["mean"]:
                    best.update(mean=mean, std=std, returns=rets, timesteps=n)
                    self.model.save(zpath)
                    mark = "  * best, saved"
                print(f"{n:>8} steps {time.time() - t0:7.1f}s  eval {mean:8.1f} +- {std:6.1f}  {[round(r, 1) for r in rets]}{mark}", flush=True)
            if time.time() - t0 > max_minutes * 60:
                print(f"wall-time cap ({max_minutes} min) reached at {n} steps", flush=True)
                return False
            return True

    env = gym.make(ENV_ID)
    model = PPO("MlpPolicy", env, seed=SEED, policy_kwargs=policy_kwargs, verbose=0, device="cpu", **kwargs)
    print(f"training tutorial PPO on {ENV_ID}: hparams {hparams} {kwargs}, up to {total_timesteps} steps / {max_minutes} min", flush=True)
    model.learn(total_timesteps=total_timesteps, callback=Checkpoints())
    env.close()
    wall = time.time() - t0
    trained = int(model.num_timesteps)

    # Everything below comes from the saved file, as a user would load it.
    best_model = PPO.load(zpath, device="cpu")
    rets = evaluate_policy_seeds(best_model)
    assert rets == best["returns"], (rets, best["returns"])
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    observations, actions = [], []
    for _ in range(TUTORIAL_N_OBS):
        action, _ = best_model.predict(obs, deterministic=True)
        assert action.dtype == np.float32 and action.shape == (3,), (action.dtype, action.shape)
        observations.append([float(v) for v in obs])
        actions.append([float(v) for v in action])
        obs, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
    env.close()
    hp = {
        k: (float(v) if isinstance(v, float) else v)
        for k, v in dict(
            n_steps=best_model.n_steps, batch_size=best_model.batch_size, n_epochs=best_model.n_epochs,
            gamma=best_model.gamma, gae_lambda=best_model.gae_lambda,
            learning_rate=best_model.learning_rate, clip_range=float(best_model.clip_range(1.0)),
            ent_coef=best_model.ent_coef, vf_coef=best_model.vf_coef, max_grad_norm=best_model.max_grad_norm,
            normalize_advantage=best_model.normalize_advantage, use_sde=best_model.use_sde,
        ).items()
    }
    record = {
        "algo": "PPO",
        "env": ENV_ID,
        **library_versions(sb3, torch, gym, mujoco),
        "seed": SEED,
        "policy_kwargs": policy_kwargs,
        "activation_fn": "tanh",
        "vecnormalize": False,
        "hyperparameters_source": "rl-zoo Hopper PPO" if hparams == "zoo" else "SB3 PPO defaults",
        "hyperparameters": hp,
        "timesteps": best["timesteps"],
        "timesteps_trained": trained,
        "train_wall_s": round(wall, 1),
        "eval_seeds": list(TUTORIAL_EVAL_SEEDS),
        "eval_mean": best["mean"],
        "eval_std": best["std"],
        "eval_returns": best["returns"],
        "checkpoints": history,
        "observations": observations,
        "actions": actions,
        "notes": (
            f"PPO('MlpPolicy', gymnasium.make('{ENV_ID}'), seed={SEED}, policy_kwargs={policy_kwargs}) "
            f"({'rl-zoo Hopper hyperparameters' if hparams == 'zoo' else 'SB3 defaults'}, no VecNormalize), "
            f"checkpointed every {TUTORIAL_CHECKPOINT_EVERY} steps; this is the best checkpoint "
            f"(at {best['timesteps']} steps) by the mean return of one deterministic episode per seed "
            f"(env.reset(seed=s), s in {list(TUTORIAL_EVAL_SEEDS)}, predict(deterministic=True)); "
            f"eval_returns are per seed in that order. 'observations' are the first {TUTORIAL_N_OBS} "
            "observations of the deterministic seed-0 rollout of this policy (raw float64), 'actions' "
            "predict(obs, deterministic=True) for each (float32, clipped to [-1, 1])."
        ),
    }
    with open(jpath, "w") as f:
        json.dump(record, f, indent=1)
        f.write("\n")
    print(f"best checkpoint: {best['timesteps']} steps, eval {best['mean']:.1f} +- {best['std']:.1f}; "
          f"trained {trained} steps in {wall:.0f} s; {zpath} {zpath.stat().st_size} bytes", flush=True)


def verify_tutorial(out: Path) -> bool:
    """Torch-free: the zip's policy.pth forward pass in numpy reproduces the recorded actions."""
    zpath, jpath = out / f"{TUTORIAL_NAME}.zip", out / f"{TUTORIAL_NAME}.json"
    rec = json.loads(jpath.read_text())
    with zipfile.ZipFile(zpath) as z:
        data = json.loads(z.read("data"))
        sd = read_torch_state_dict(z.read("policy.pth"))
    space, _ = safe_unpickle(base64.b64decode(data["action_space"][":serialized:"]))
    low = np.asarray(space.low, dtype=np.float32)
    high = np.asarray(space.high, dtype=np.float32)
    x32 = np.asarray(rec["observations"], dtype=np.float64).astype(np.float32)
    acts = np.stack([forward("PPO", sd, x, low, high, "tanh") for x in x32])
    err = float(np.max(np.abs(acts.astype(np.float64) - np.asarray(rec["actions"], dtype=np.float64))))
    good = err <= TOL
    shapes = ", ".join(f"{k}{list(v.shape)}" for k, v in sd.items())
    print(f"{'ok  ' if good else 'FAIL'} {TUTORIAL_NAME}: max |numpy f32 - predict| = {err:.3g}, "
          f"{zpath.stat().st_size} bytes zip, {jpath.stat().st_size} bytes json, eval {rec['eval_mean']:.1f} "
          f"+- {rec['eval_std']:.1f} at {rec['timesteps']} steps")
    print(f"  policy.pth: {shapes}")
    return good


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--verify", action="store_true", help="only check the fixtures in --out (numpy only, no torch)")
    ap.add_argument("--tutorial", action="store_true", help="make docs/tutorial/ppo_hopper.{zip,json} instead (see the docstring)")
    ap.add_argument("--tutorial-steps", type=int, default=TUTORIAL_STEPS)
    ap.add_argument("--tutorial-minutes", type=float, default=TUTORIAL_MINUTES, help="wall-time cap on the training")
    ap.add_argument("--tutorial-hparams", choices=("sb3", "zoo"), default=TUTORIAL_HPARAMS)
    args = ap.parse_args()
    if args.tutorial:
        out = TUTORIAL_OUT if args.out == DEFAULT_OUT else args.out
        if not args.verify:
            os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
            os.environ.setdefault("OMP_NUM_THREADS", "1")
            train_tutorial(out, args.tutorial_steps, args.tutorial_hparams, args.tutorial_minutes)
        ok = verify_tutorial(out)
        print("tutorial model verified" if ok else "VERIFY FAILED")
        return 0 if ok else 1
    if not args.verify:
        os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")
        train_and_write(args.out)
    ok = verify(args.out)
    print("all fixtures verified" if ok else "VERIFY FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
