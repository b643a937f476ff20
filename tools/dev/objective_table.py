"""The per-network objective table of docs/results/strength/objectives.md.

Reads the budget-1500 paper record (docs/results/paper-1500/runs.jsonl), whose observation
rows on Hopper, Walker2d and Ant choose their objective per victim and seed (`--objective
auto`: each run records its screen), and the same record before the screen existed (a git
revision: those rows' runs are the fixed objective, reward+failure+margin, at budget 1500).
Prints, per network and seed, each candidate's screen episode (budget 200), each full-budget
search that ran, the fixed objective's full-budget episode, the kept episode, and Zhang's
learned adversary on the same seed; then the per-network means.

    python3 tools/dev/objective_table.py [--before REV] > docs/results/strength/objectives.md
"""

import argparse
import json
import statistics
import subprocess
import sys

RECORD = "docs/results/paper-1500/runs.jsonl"
ENVS = ["Hopper-v4", "Walker2d-v4", "Ant-v4"]
NETWORKS = ["Nominal", "ATLA", "ATLA-LSTM-SA"]


def load(text):
    runs = {}
    for line in text.splitlines():
        if line.strip():
            r = json.loads(line)
            runs[(r["key"], r["seed"])] = r
    return runs


def mean_std(xs):
    return f"{statistics.mean(xs):.0f} ± {statistics.pstdev(xs):.0f}" if xs else "—"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="084149b", help="a revision whose record predates the screen")
    args = ap.parse_args()
    now = load(open(RECORD).read())
    before = load(subprocess.run(["git", "show", f"{args.before}:{RECORD}"], check=True, capture_output=True, text=True).stdout)
    out = sys.stdout
    out.write("| network | seed | fixed (rfm) @1500 | rfm @200 | reward @200 | rfm @1500 | reward @1500 | kept | Zhang |\n")
    out.write("|---|---|---|---|---|---|---|---|---|\n")
    summary = []
    for env in ENVS:
        for net in NETWORKS:
            key = f"{env}/{net}/zero_one_obs"
            fixed, kept, zhang, best_single = [], [], [], {"rfm": [], "reward": []}
            complete = True
            for seed in range(10):
                r, old, z = now.get((key, seed)), before.get((key, seed)), now.get((f"{env}/{net}/zhang", seed))
                if r is None or "screen" not in r:
                    complete = False
                    continue
                c = r["screen"]["candidates"]
                cell = lambda x: "—" if x is None else f"{x:.0f}"
                fixed.append(old["total_reward"])
                kept.append(r["total_reward"])
                zhang.append(z["total_reward"])
                out.write(
                    f"| {env} {net} | {seed} | {old['total_reward']:.0f} | {c[0]['total_reward']:.0f} | "
                    f"{c[1]['total_reward']:.0f} | {cell(c[0].get('searched_total_reward'))} | "
                    f"{cell(c[1].get('searched_total_reward'))} | **{r['total_reward']:.0f}** | {z['total_reward']:.0f} |\n"
                )
            summary.append((env, net, len(kept), fixed, kept, zhang, complete))
    out.write("\n| network | seeds | fixed objective (before) | auto (now) | Zhang's adversary | auto beats Zhang |\n")
    out.write("|---|---|---|---|---|---|\n")
    for env, net, n, fixed, kept, zhang, complete in summary:
        beats = "—" if not kept else ("yes" if statistics.mean(kept) < statistics.mean(zhang) else "**no**")
        out.write(f"| {env} {net} | {n} | {mean_std(fixed)} | {mean_std(kept)} | {mean_std(zhang)} | {beats} |\n")


if __name__ == "__main__":
    main()
