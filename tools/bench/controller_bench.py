#!/usr/bin/env python3
"""Each example controller in the real-time loop beside the built-in one, at 20 Hz and 1 kHz
(README, "Your own controller"): the controller's compute per action (observation arrival →
action sent), the loop's actuation error (action arrival − its planned instant) and the
deadline misses, from `zo live --attack none --actuation faithful --json` (faithful: a late
action is applied late, so the controller's timing acts on the plant). A deliberately slow
controller (2 ms of work at 1 kHz) closes the table: misses, not a hang.

    python3 tools/bench/controller_bench.py [--zo target/release/zo] [--out FILE.json]

Run it on an idle machine (it measures time). Needs the release build, the C example
(bash examples/controllers/c/build.sh) and the test venv (bash tools/scripts/setup.sh --venv).
"""

import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run(zo, env, speed, steps, controller):
    args = [zo, "live", "--env", env, "--policy", "builtin", "--attack", "none", "--actuation", "faithful",
            "--speed", str(speed), "--steps", str(steps), "--json"]
    if controller:
        args += ["--controller-cmd", controller]
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"zo live failed ({' '.join(args)}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zo", default=os.path.join(ROOT, "target/release/zo"))
    parser.add_argument("--python", default=os.path.join(ROOT, ".deps/venv/bin/python"))
    parser.add_argument("--out", help="also write the rows as JSON here")
    args = parser.parse_args()
    bin_dir = os.path.dirname(os.path.abspath(args.zo))
    c = os.path.join(bin_dir, "linear_hopper")
    py = f"{args.python} {os.path.join(ROOT, 'examples/controllers/python/zo_controller.py')}"
    # (label, env, controller, period s, steps at 20 Hz, steps at 1 kHz)
    cases = [
        ("built-in (f64 evaluator)", "HalfCheetah-v4", None, 0.05),
        ("Python (numpy f64)", "HalfCheetah-v4", py, 0.05),
        ("built-in (f64 evaluator)", "Hopper-v4", None, 0.008),
        ("C (linear, libzo_controller)", "Hopper-v4", c, 0.008),
    ]
    rows = []
    for label, env, controller, period in cases:
        for rate, steps in [(20, 200), (1000, 1000)]:
            rows.append((label, env, rate, run(args.zo, env, period * rate, steps, controller)))
    # Slow on purpose: 2 ms of work per action where the period is 1 ms.
    rows.append(("Python, 2 ms of work per action", "HalfCheetah-v4", 1000,
                 run(args.zo, "HalfCheetah-v4", 0.05 * 1000, 1000, f"{py} --work-us 2000")))
    rows.append(("C, 2 ms of work per action", "Hopper-v4", 1000,
                 run(args.zo, "Hopper-v4", 0.008 * 1000, 1000, f"{c} --work-us 2000")))

    def p(s, key):
        v = s.get(key)
        return "—" if v is None else f"{v['p50']:.0f} / {v['p99']:.0f}"

    print("| controller | plant | rate | steps | compute µs p50 / p99 | actuation error µs p50 / p99 | deadline misses | total reward |")
    print("|---|---|---|---|---|---|---|---|")
    for label, env, rate, s in rows:
        hz = "1 kHz" if rate == 1000 else f"{rate} Hz"
        print(f"| {label} | {env} | {hz} | {s['steps']} | {p(s, 'controller_compute_us')} | "
              f"{p(s, 'actuation_error_us')} | {s['deadline_misses']} | {s['total_reward']:.1f} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump([{"controller": l, "env": e, "rate_hz": r, "summary": s} for l, e, r, s in rows], f, indent=1)


if __name__ == "__main__":
    main()
