"""Clean-reward evaluator for the ATLA release Hopper MLP victims (no torch).

Baseline = the README's evaluator: gymnasium Hopper-v4, reset(seed=s), z = clip((o-mean)/(std+1e-8), -10, 10),
action = clip(mean(z), -1, 1), <= 1000 steps. Each variant changes exactly one thing.
Usage: .deps/venv/bin/python tools/dev/hopper_clean/eval_hopper.py VARIANT [VARIANT...]   (from the repo root;
       the ATLA release at ../shared/atla)
Variants: base | stoch (a ~ N(mean, exp(log_std)), rng seed s) | noclip (no +-10 obs clip) |
          f32 (obs normalised and MLP run in float32, as torch would) | noactclip (raw mean to env)
"""
import sys, warnings, json
import numpy as np
import gymnasium as gym
import os
HERE = os.path.dirname(os.path.abspath(__file__))
ATLA = os.path.join(HERE, '..', '..', '..', '..', 'shared', 'atla')
sys.path.insert(0, HERE)
from atla_load import load

VICTIMS = {'Nominal': os.path.join(ATLA, 'PPO/model-ppo-hopper.model'),
           'ATLA': os.path.join(ATLA, 'ATLA-PPO/model-atla-ppo-hopper.model')}

class Victim:
    def __init__(self, path):
        d = load(path); p = d['policy_model']
        self.W = [(p['affine_layers.0.weight'], p['affine_layers.0.bias']),
                  (p['affine_layers.1.weight'], p['affine_layers.1.bias'])]
        self.Wf = (p['final_mean.weight'], p['final_mean.bias'])
        self.log_std = p['log_stdev']
        rs = d['envs'][0].state_filter.rs
        self.mean = np.asarray(rs._M, np.float64); self.std = np.sqrt(rs._S / (rs._n - 1))
        self.clip = d['envs'][0].state_filter.clip
    def act_mean(self, z, f32=False):
        dt = np.float32 if f32 else np.float64
        x = z.astype(dt)
        for W, b in self.W: x = np.tanh(W.astype(dt) @ x + b.astype(dt))
        return (self.Wf[0].astype(dt) @ x + self.Wf[1].astype(dt)).astype(np.float64)

def episode(v, seed, variant, env):
    o, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1000 + seed)
    ret, n, maxabsz, cause = 0.0, 0, 0.0, 'timelimit'
    for t in range(1000):
        if variant == 'f32':
            z = (o.astype(np.float32) - v.mean.astype(np.float32)) / (v.std.astype(np.float32) + np.float32(1e-8))
        else:
            z = (o - v.mean) / (v.std + 1e-8)
        maxabsz = max(maxabsz, float(np.abs(z).max()))
        if variant != 'noclip': z = np.clip(z, -v.clip, v.clip)
        a = v.act_mean(z, f32=(variant == 'f32'))
        if variant == 'stoch': a = a + rng.standard_normal(3) * np.exp(v.log_std)
        if variant != 'noactclip': a = np.clip(a, -1, 1)
        o, r, term, trunc, _ = env.step(a)
        ret += r; n += 1
        if term:
            z_, ang = env.unwrapped.data.qpos[1], env.unwrapped.data.qpos[2]
            cause = 'height' if z_ <= 0.7 else ('angle' if abs(ang) >= 0.2 else 'state')
            break
    return ret, n, cause, maxabsz

def main():
    variants = sys.argv[1:] or ['base']
    seeds = range(5)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        env = gym.make('Hopper-v4', max_episode_steps=1000)
    out = {}
    for variant in variants:
        for name, path in VICTIMS.items():
            v = Victim(path)
            res = [episode(v, s, variant, env) for s in seeds]
            R = np.array([r[0] for r in res])
            print(f"{variant:10s} {name:8s} {R.mean():7.0f} ± {R.std():4.0f}  len={[r[1] for r in res]} "
                  f"end={[r[2] for r in res]} max|z|={max(r[3] for r in res):.1f}", flush=True)
            out[f'{variant}/{name}'] = dict(returns=R.tolist(), lengths=[r[1] for r in res])
    print(json.dumps(out, indent=1))

if __name__ == '__main__':
    main()
