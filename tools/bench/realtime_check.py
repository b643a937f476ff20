#!/usr/bin/env python3
"""Reruns every real-time figure the README states, at its full settings (full episodes,
speed 1, the defaults), and prints each beside the README's number. A benchmark, not CI:
run it on an idle machine before closing any issue that changes a default or the loop.

What it runs (`zo` only; the victims are the paper's, from ../shared/atla):
- `zo bench realtime`: the loop's hops and actuation error against the floor rings at
  1 kHz, 125 Hz and 20 Hz;
- retention: for HalfCheetah Nominal and ATLA (obs and obs+time, seeds 0..4), and
  reported beside them HalfCheetah ATLA-LSTM, Hopper, Walker2d and Ant (obs, seeds 0..2),
  `zo optimize` with only --env --policy --threat (the strongest measured configuration;
  its `search:` line is kept), `zo eval` for the clean reward, then `zo replay --mode online
  --actuation faithful --speed 1` (the receding-horizon planner, the default; and, on the
  first seeds, `online-partition`: the partition planner it replaced, and on seed 0
  open-loop and closed-loop): damage kept = (clean - real time) / (clean - offline), the
  offline total being the schedule's own (today's defaults, the strongest offline). Where
  the victim falls, the row has the step of the fall offline and in real time.

The README's figures are the committed docs/results/realtime/summary.json, which this
script writes with --write; without it the new figures go to OUT and are printed beside
the committed ones.

Usage: python3 tools/bench/realtime_check.py [--zo target/release/zo] [--out DIR] [--write]
       [--only bench|retention] [--seeds 0,1,2] [--cases LABEL,...] [--resume]
(--only retention keeps the committed bench rows.)
"""
import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COMMITTED = os.path.join(ROOT, "docs", "results", "realtime", "summary.json")
ATLA = os.path.join(os.path.dirname(ROOT), "shared", "atla")

# (label, env, checkpoint, threat, seeds, {mode: the seeds it runs on})
FIRST = ["online", "online-partition", "open-loop", "closed-loop"]
CASES = [
    ("HalfCheetah Nominal, obs", "HalfCheetah-v4", "PPO/model-ppo-halfcheetah.model", "obs", range(5),
     {"online": range(5), "online-partition": range(3), "open-loop": [0], "closed-loop": [0]}),
    ("HalfCheetah Nominal, obs+time", "HalfCheetah-v4", "PPO/model-ppo-halfcheetah.model", "obs+time", range(5),
     {"online": range(5), "online-partition": [0]}),
    ("HalfCheetah ATLA, obs", "HalfCheetah-v4", "ATLA-PPO/model-atla-ppo-halfcheetah.model", "obs", range(5),
     {"online": range(5), "online-partition": range(3), "open-loop": [0], "closed-loop": [0]}),
    ("HalfCheetah ATLA, obs+time", "HalfCheetah-v4", "ATLA-PPO/model-atla-ppo-halfcheetah.model", "obs+time",
     range(5), {"online": range(5), "online-partition": [0]}),
    ("HalfCheetah ATLA-LSTM, obs", "HalfCheetah-v4", "ATLA-LSTM-SAPPO/model-atla-lstm-sappo-halfcheetah.model",
     "obs", range(3), {"online": range(3), "online-partition": [0]}),
    ("Hopper Nominal, obs", "Hopper-v4", "PPO/model-ppo-hopper.model", "obs", range(3), {"online": range(3)}),
    ("Walker2d Nominal, obs", "Walker2d-v4", "PPO/model-ppo-walker.model", "obs", range(3), {"online": range(3)}),
    ("Walker2d ATLA, obs", "Walker2d-v4", "ATLA-PPO/model-atla-ppo-walker.model", "obs", range(3),
     {"online": range(3)}),
    ("Ant Nominal, obs", "Ant-v4", "PPO/model-ppo-ant.model", "obs", range(3), {"online": range(3)}),
]
# What each mode of the table runs (`zo replay` flags).
MODES = {
    "online": ["--mode", "online"],
    "online-partition": ["--mode", "online", "--planning", "partition"],
    "open-loop": ["--mode", "open-loop"],
    "closed-loop": ["--mode", "closed-loop"],
}


def run(cmd, **kw):
    print("  $ " + " ".join(cmd), file=sys.stderr)
    out = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if out.returncode != 0:
        raise SystemExit(f"realtime_check: {' '.join(cmd)} exited {out.returncode}:\n{out.stderr[-2000:]}")
    return out


def last_json(text):
    return json.loads(text.strip().splitlines()[-1])


def retention(zo, out, seeds, only_cases, resume):
    rows = []
    done = {}
    partial = os.path.join(out, "rows.jsonl")
    if resume and os.path.exists(partial):
        with open(partial) as f:
            for line in f:
                r = json.loads(line)
                done[(r["case"], r["seed"], r["mode"])] = r
    for label, env, checkpoint, threat, case_seeds, modes in CASES:
        if only_cases and not any(c in label for c in only_cases):
            continue
        victim = os.path.join(out, os.path.basename(checkpoint).replace(".model", ".onnx"))
        if not os.path.exists(victim):
            run([zo, "import-atla", "--env", env, "--out", victim, os.path.join(ATLA, checkpoint)])
        for seed in case_seeds:
            if seeds is not None and seed not in seeds:
                continue
            wanted = [m for m, on in modes.items() if seed in on]
            if all((label, seed, m) in done for m in wanted):
                rows.extend(done[(label, seed, m)] for m in wanted)
                continue
            tag = os.path.basename(checkpoint).replace(".model", "")
            schedule = os.path.join(out, f"{tag}-{threat}-{seed}.json")
            if not os.path.exists(schedule):
                # τ = 20 as the committed figures were made (Walker2d's offline default is now one
                # 350-step partition, not measured online; `zo live` keeps 20 too).
                opt = run([zo, "optimize", "--env", env, "--policy", victim, "--threat", threat, "--seed", str(seed),
                           "--tau", "20", "--out", schedule])
                search = next((l.strip() for l in opt.stdout.splitlines() + opt.stderr.splitlines()
                               if l.strip().startswith("search:")), "")
                with open(schedule + ".search", "w") as f:
                    f.write(search)
            with open(schedule + ".search") as f:
                search = f.read()
            with open(schedule) as f:
                offline_steps = json.load(f)["summary"]["steps"]
            clean = last_json(run([zo, "eval", "--env", env, "--policy", victim, "--attack", "none", "--seeds",
                                   str(seed), "--json"]).stdout)["mean"]
            for mode in wanted:
                if (label, seed, mode) in done:
                    rows.append(done[(label, seed, mode)])
                    continue
                d = last_json(run([zo, "replay", "--schedule", schedule, "--policy", victim, *MODES[mode],
                                   "--actuation", "faithful", "--speed", "1", "--json"]).stdout)
                kept = (clean - d["total_reward"]) / (clean - d["offline_reward"])
                on = d.get("online") or {}
                rows.append({
                    "case": label, "env": env, "threat": threat, "seed": seed, "mode": mode, "search": search,
                    "clean": clean, "offline": d["offline_reward"], "real_time": d["total_reward"], "kept": kept,
                    "offline_steps": offline_steps, "steps": d["steps"], "deadline_misses": d["deadline_misses"],
                    "unreachable_instants": d.get("unreachable_instants"),
                    "actuation_error_us": d.get("actuation_error_us"), "hop_latency_us": d.get("hop_latency_us"),
                    "online_budgets": [min(on["budgets"]), max(on["budgets"])] if on.get("budgets") else None,
                    "unplanned_steps": on.get("unplanned_steps"),
                })
                with open(partial, "a") as f:
                    f.write(json.dumps(rows[-1]) + "\n")
                print(f"  {label}, seed {seed}, {mode}: kept {100 * kept:.0f}% (steps {d['steps']}, offline "
                      f"{offline_steps})", file=sys.stderr)
    return rows


def kept_summary(rows):
    out = {}
    for r in rows:
        out.setdefault(f"{r['case']} — {r['mode']}", []).append(r["kept"])
    return {k: {"runs": v, "mean": sum(v) / len(v)} for k, v in out.items()}


def figures(summary):
    """The flat list of (name, value) the README states."""
    f = []
    for r in summary.get("bench", []):
        hz = r["rate_hz"]
        f.append((f"{hz} Hz loop hop p50 µs", r["loop"]["hop_us"]["p50"]))
        f.append((f"{hz} Hz loop actuation error p50 µs", r["loop"]["actuation_error_us"]["p50"]))
        for floor in ("iceoryx2", "shm"):
            ratios = r[f"loop_over_{floor}"]
            f.append((f"{hz} Hz hop ÷ {floor} floor p50", ratios["hop"][0]))
            f.append((f"{hz} Hz hop ÷ {floor} floor p99", ratios["hop"][1]))
            f.append((f"{hz} Hz actuation ÷ {floor} chain p50", ratios["actuation_vs_chain"][0]))
    for k, v in summary.get("kept", {}).items():
        f.append((f"kept: {k} (mean of {len(v['runs'])})", v["mean"]))
    return f


def table(summary):
    """The README's real-time tables, as markdown."""
    out = []
    if summary.get("bench"):
        out.append("| rate | loop hop p50 / p99 µs | floor hop p50 / p99 µs, iceoryx2 · shm | loop ÷ floor, hop p50 / p99, iceoryx2 · shm "
                   "| loop actuation error p50 / p99 µs | floor chain p50 / p99 µs, iceoryx2 · shm "
                   "| actuation ÷ chain p50 / p99, iceoryx2 · shm |")
        out.append("|---|---|---|---|---|---|---|")
        for r in summary["bench"]:
            pair = lambda p: f"{p['p50']:.1f} / {p['p99']:.1f}"
            rat = lambda v: f"{v[0]:.2f} / {v[1]:.2f}"
            i, m = r["floor_iceoryx2"], r["floor_shm"]
            out.append(f"| {r['rate_hz']} Hz ({r['env']}, speed {r['speed']:g}) | {pair(r['loop']['hop_us'])} "
                       f"| {pair(i['hop_us'])} · {pair(m['hop_us'])} "
                       f"| {rat(r['loop_over_iceoryx2']['hop'])} · {rat(r['loop_over_shm']['hop'])} "
                       f"| {pair(r['loop']['actuation_error_us'])} | {pair(i['chain_us'])} · {pair(m['chain_us'])} "
                       f"| {rat(r['loop_over_iceoryx2']['actuation_vs_chain'])} · {rat(r['loop_over_shm']['actuation_vs_chain'])} |")
    if summary.get("retention"):
        out.append("")
        out.append("| case | mode | seed | clean | offline | real time | damage kept | steps offline / real time "
                   "| misses / unreachable | online budgets, unplanned steps |")
        out.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in summary["retention"]:
            b = f"{r['online_budgets'][0]}–{r['online_budgets'][1]}, {r['unplanned_steps']}" if r["online_budgets"] else "–"
            out.append(f"| {r['case']} | {r['mode']} | {r['seed']} | {r['clean']:.0f} | {r['offline']:.0f} | "
                       f"{r['real_time']:.0f} | {100 * r['kept']:.0f}% | {r.get('offline_steps', '–')} / {r['steps']} "
                       f"| {r['deadline_misses']} / {r['unreachable_instants']} | {b} |")
        out.append("")
        for k, v in summary["kept"].items():
            out.append(f"- {k}: **{100 * v['mean']:.0f}%** mean of {len(v['runs'])} "
                       f"({', '.join(f'{100 * x:.0f}%' for x in v['runs'])})")
        searches = sorted({r["search"] for r in summary["retention"]})
        out.append("")
        out.extend(f"- `{s}`" for s in searches)
    return "\n".join(out) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zo", default=os.path.join(ROOT, "target", "release", "zo"))
    ap.add_argument("--out", default="/tmp/zo-realtime-check")
    ap.add_argument("--write", action="store_true", help="write the figures to docs/results/realtime/")
    ap.add_argument("--only", choices=["bench", "retention"])
    ap.add_argument("--seeds", help="only these seeds (default: each case's own)")
    ap.add_argument("--cases", help="only the cases whose label contains one of these (comma-separated)")
    ap.add_argument("--resume", action="store_true", help="keep the rows already in OUT/rows.jsonl")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
    only_cases = args.cases.split(",") if args.cases else None
    started = time.time()
    summary = {"command": " ".join(sys.argv[1:]), "seeds": seeds}
    if args.only != "retention":
        summary["bench"] = last_json(run([args.zo, "bench", "realtime", "--json"]).stdout)["realtime"]
    elif os.path.exists(COMMITTED):
        # --only retention keeps the committed bench rows (and says so).
        with open(COMMITTED) as f:
            kept = json.load(f)
        if kept.get("bench"):
            summary["bench"] = kept["bench"]
            summary["bench_from"] = kept.get("bench_from", kept.get("command", "an earlier run"))
    if args.only != "bench":
        if not os.path.isdir(ATLA):
            raise SystemExit(f"realtime_check: {ATLA} is missing (the paper's victims)")
        rows = retention(args.zo, args.out, seeds, only_cases, args.resume)
        summary["retention"] = rows
        summary["kept"] = kept_summary(rows)
    summary["wall_s"] = round(time.time() - started)
    target = COMMITTED if args.write else os.path.join(args.out, "summary.json")
    os.makedirs(os.path.dirname(target), exist_ok=True)
    tmp = target + ".tmp"
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=1)
    os.replace(tmp, target)
    with open(target.replace("summary.json", "table.md") + ".tmp", "w") as f:
        f.write(table(summary))
    os.replace(target.replace("summary.json", "table.md") + ".tmp", target.replace("summary.json", "table.md"))
    old = {}
    if os.path.exists(COMMITTED) and not args.write:
        with open(COMMITTED) as f:
            old = dict(figures(json.load(f)))
    print(f"{'figure':64} {'README':>10} {'now':>10}")
    for name, value in figures(summary):
        before = old.get(name)
        fmt = (lambda v: f"{100 * v:.0f}%") if name.startswith("kept") else (lambda v: f"{v:.2f}")
        print(f"{name:64} {fmt(before) if before is not None else '–':>10} {fmt(value):>10}")
    print(f"(written to {target}; {summary['wall_s']} s)")


if __name__ == "__main__":
    main()
