#!/usr/bin/env python3
"""PNG copies of a `zo report paper`, `zo report dubins` or `zo report strength` folder's charts, drawn with
matplotlib from its report.json (an independent renderer of the same numbers the SVGs show).

Usage: .deps/venv/bin/python tools/report_png.py DIR
Writes, for a paper report, DIR/table-i.png, table-ii.png, table-iii.png (and
table-*-paper-protocol.png for the paper protocol's rows), fig5-tau-sweep.png, fig6-traces.png; for a Dubins report, DIR/trajectory.png and sweep.png (each through a
temporary file and a rename); for a strength study (study.json), DIR/study.png."""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save(fig, path):
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def tables(report, out):
    for protocol in report.get("protocols", ["design"]):
        for table in ("I", "II", "III"):
            table_chart(report, out, table, protocol)


def table_chart(report, out, table, protocol):
    """One table's bars under one protocol (the paper protocol's rows: table-*-paper-protocol.png)."""
    rows = [r for r in report["rows"] if r["table"] == table and r.get("protocol", "design") == protocol]
    if not rows:
        return
    columns = list(dict.fromkeys(r["label"] for r in rows))
    groups = list(dict.fromkeys(f"{r['env'].split('-')[0]} {r['network']}" for r in rows))
    width = 0.8 / len(columns)
    fig, ax = plt.subplots(figsize=(max(6.4, 0.9 * len(groups) * len(columns) ** 0.5), 4.2))
    for k, col in enumerate(columns):
        xs, ours, paper = [], [], []
        for g, name in enumerate(groups):
            row = next(r for r in rows if r["label"] == col and f"{r['env'].split('-')[0]} {r['network']}" == name)
            xs.append(g + (k - (len(columns) - 1) / 2) * width)
            ours.append(row["mean"] if row["mean"] is not None else float("nan"))
            paper.append(row["paper_mean"])
        ax.bar(xs, ours, width * 0.95, label=f"{col} (ours)")
        ax.scatter(xs, paper, marker="_", s=200, color="black", zorder=3,
                   label="the paper's mean" if k == 0 else None)
    ax.axhline(0, color="grey", lw=0.8)
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels(groups, rotation=45, ha="right")
    ax.set_ylabel("total reward")
    suffix = "-paper-protocol" if protocol == "paper" else ""
    ax.set_title(f"Table {table}" + (" (paper protocol)" if protocol == "paper" else ""))
    ax.legend(fontsize=8)
    save(fig, os.path.join(out, f"table-{table.lower()}{suffix}.png"))


def sweep(report, out):
    pts = [s for s in report["tau_sweep"] if s["mean"] is not None]
    if not pts:
        return
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ax.errorbar([s["tau"] for s in pts], [s["mean"] for s in pts], yerr=[s["std"] for s in pts],
                marker="o", capsize=3)
    ax.set_xlabel("τ (steps per partition)")
    ax.set_ylabel("total reward (mean ± std)")
    ax.set_title("HalfCheetah Nominal, Zero-One (observation) vs τ")
    save(fig, os.path.join(out, "fig5-tau-sweep.png"))


def traces(report, out):
    if not report["traces"]:
        return
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for t in report["traces"]:
        if t["cumulative_reward"]:
            ax.plot(range(1, len(t["cumulative_reward"]) + 1), t["cumulative_reward"], label=t["name"])
    ax.set_xlabel("control step")
    ax.set_ylabel("cumulative reward")
    ax.set_title("HalfCheetah Nominal: cumulative reward under each attack")
    ax.legend(fontsize=8)
    save(fig, os.path.join(out, "fig6-traces.png"))


def dubins(report, out):
    t = report["trajectory"]
    fig, ax = plt.subplots(figsize=(6.4, 6))
    for name, path, color in (("lead", t["clean"]["lead"], "black"),
                              ("wingman, clean", t["clean"]["wingman"], "tab:blue"),
                              ("wingman, attacked", t["attacked"]["wingman"], "tab:red")):
        xs, ys = [p[0] for p in path], [p[1] for p in path]
        ax.plot(xs, ys, color=color, label=name)
        ax.plot(xs[0], ys[0], "o", color=color)
        if len(xs) > 1:
            ax.annotate("", xy=(xs[-1], ys[-1]), xytext=(xs[-2], ys[-2]),
                        arrowprops=dict(arrowstyle="->", color=color))
    if t["collision"]:
        end = t["attacked"]["wingman"][-1]
        ax.plot(end[0], end[1], "o", ms=14, mfc="none", mec="red")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"DubinsRejoin seed {t['seed']}: Zero-One observation attack, ε = {t['eps']}")
    ax.legend(fontsize=8)
    save(fig, os.path.join(out, "trajectory.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4))
    for attack, style in (("zero-one-obs", "o-"), ("zero-one-combined", "s--")):
        rows = [r for r in report["rows"] if r["attack"] == attack]
        ax.plot([r["eps"] for r in rows], [r["collisions"] / r["seeds"] for r in rows], style, label=attack)
    ax.set_xscale("log")
    ax.set_xlabel("ε (normalized observation)")
    ax.set_ylabel("fraction of initial conditions that collide")
    ax.set_title("DubinsRejoin: collision rate vs ε")
    ax.legend(fontsize=8)
    save(fig, os.path.join(out, "sweep.png"))


def strength(study, out):
    """Every seed as a point, the mean as a bar, ± one std as a whisker, reference lines."""
    configs = study["configurations"]
    fig, ax = plt.subplots(figsize=(max(6.4, 0.55 * len(configs) + 2), 4.6))
    for k, c in enumerate(configs):
        values = [r["total_reward"] for r in c["runs"]]
        if not values:
            continue
        n = len(values)
        xs = [k + (j / (n - 1) - 0.5) * 0.4 if n > 1 else k for j in range(n)]
        ax.scatter(xs, values, s=14, alpha=0.6)
        ax.hlines(c["mean"], k - 0.3, k + 0.3, color="black", lw=2.5)
        ax.vlines(k, c["mean"] - c["std"], c["mean"] + c["std"], color="black", lw=1)
    for r in study.get("references", []):
        ax.axhline(r["value"], color="#c03030", ls="--", lw=1)
        ax.annotate(f"{r['name']} ({r['value']:.0f})", (len(configs) - 0.5, r["value"]), color="#c03030",
                    fontsize=8, ha="right", va="bottom")
    ax.set_xticks(range(len(configs)))
    ax.set_xticklabels([c["label"] for c in configs], rotation=40, ha="right")
    ax.set_ylabel("total reward")
    ax.axhline(0, color="grey", lw=0.8)
    save(fig, os.path.join(out, "study.png"))


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    if os.path.exists(os.path.join(out, "study.json")):
        with open(os.path.join(out, "study.json")) as f:
            strength(json.load(f), out)
        return
    with open(os.path.join(out, "report.json")) as f:
        report = json.load(f)
    if report.get("format", "").startswith("zo-report-dubins"):
        dubins(report, out)
        return
    tables(report, out)
    sweep(report, out)
    traces(report, out)


if __name__ == "__main__":
    main()
