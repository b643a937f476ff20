"""The per-network screen table of docs/results/strength/objectives.md.

Reads the budget-1500 paper record (docs/results/paper-1500/runs.jsonl), whose observation
rows on Hopper and Walker2d choose their objective (and on Hopper their partition length τ)
per victim and seed (each run records its screen), and the same record before the screen
existed (a git revision: those rows' runs are the fixed objective, reward+failure+margin, at
τ = 20 and budget 1500). Prints, per network and seed, every candidate's screen episode
(budget 200) and, where the screen searched it again, its full-budget episode; the fixed
objective's episode from before; the kept episode; and Zhang's learned adversary on the same
seed. Then the per-network means, and how often the kept episode beats Zhang's.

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

HEAD = """# The screen per network: `--objective auto` and the screened τ on the paper's networks (issue 40)

The observation rows of Hopper and Walker2d in the budget-1500 paper record
(`docs/results/paper-1500/`, design protocol, the paper's ε, seeds 0..9), each with its screen
(`adversary::screen`; LEDGER.md, "The objective per network" and "Partition length"). Each
candidate is an objective (`rfm`: reward+failure+margin, the fixed objective; `reward`: the
plain reward) at a partition length τ: Hopper screens τ = 20 and the authors' long window
(300 feed-forward, 600 recurrent, its continuation one partition long there too); Walker2d runs
one τ (350 feed-forward, 700 recurrent). Every candidate's screen episode is at budget 200;
`→ N` is its full-budget search (the contenders: within 50% of the lowest screen total).
"before" is the fixed objective's own episode at τ = 20 from the record before the screen
existed (revision {before}). The kept episode (**bold**) is the lowest of all; Zhang's learned
adversary is the record's `zhang` row on the same seed. Lower is more damaging. Ant's rows
keep the fixed objective and no screen (LEDGER.md), so they are not here.

Made by `python3 tools/dev/objective_table.py > docs/results/strength/objectives.md` from the
record as committed.

"""


def load(text):
    runs = {}
    for line in text.splitlines():
        if line.strip():
            r = json.loads(line)
            runs[(r["key"], r["seed"])] = r
    return runs


def mean_std(xs):
    return f"{statistics.mean(xs):.0f} ± {statistics.pstdev(xs):.0f}" if xs else "—"


def short(objective):
    return "rfm" if objective.startswith("reward+failure+margin") else objective


def candidate_cell(c, tau):
    name = f"{short(c['objective'])}@{c.get('tau', tau)}"
    full = c.get("searched_total_reward")
    return f"{name} {c['total_reward']:.0f}" + ("" if full is None else f" → {full:.0f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", default="084149b", help="a revision whose record predates the screen")
    args = ap.parse_args()
    now = load(open(RECORD).read())
    before = load(subprocess.run(["git", "show", f"{args.before}:{RECORD}"], check=True, capture_output=True, text=True).stdout)
    settings = json.load(open(RECORD.replace("runs.jsonl", "settings.json")))["attacks"]
    out = sys.stdout
    out.write(HEAD.format(before=args.before))
    out.write("| network | seed | candidates: screen @200 → full @1500 | before (rfm@20) | kept | Zhang |\n")
    out.write("|---|---|---|---|---|---|\n")
    summary = []
    for env in ENVS:
        for net in NETWORKS:
            key = f"{env}/{net}/zero_one_obs"
            tau = settings[key]["tau"]
            fixed, kept, zhang, beats = [], [], [], 0
            for seed in range(10):
                r, old, z = now.get((key, seed)), before.get((key, seed)), now.get((f"{env}/{net}/zhang", seed))
                if r is None or "screen" not in r:
                    continue
                cells = "; ".join(candidate_cell(c, tau) for c in r["screen"]["candidates"])
                fixed.append(old["total_reward"])
                kept.append(r["total_reward"])
                zhang.append(z["total_reward"])
                beats += r["total_reward"] < z["total_reward"]
                out.write(
                    f"| {env} {net} | {seed} | {cells} | {old['total_reward']:.0f} | "
                    f"**{r['total_reward']:.0f}** ({r['steps']} steps) | {z['total_reward']:.0f} |\n"
                )
            if kept:
                summary.append((env, net, fixed, kept, zhang, beats))
    out.write("\n| network | seeds | before: rfm at τ = 20 | the screen (now) | Zhang's adversary | beats Zhang: mean, seeds |\n")
    out.write("|---|---|---|---|---|---|\n")
    for env, net, fixed, kept, zhang, beats in summary:
        mean = "yes" if statistics.mean(kept) < statistics.mean(zhang) else "**no**"
        out.write(
            f"| {env} {net} | {len(kept)} | {mean_std(fixed)} | {mean_std(kept)} | {mean_std(zhang)} | "
            f"{mean}, {beats} of {len(kept)} |\n"
        )


if __name__ == "__main__":
    main()
