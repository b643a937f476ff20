#!/usr/bin/env python3
"""The recorder's cost, measured side by side: `zo live` on the built-in victim with and
without `--mcap`, at 20 Hz (HalfCheetah-v4 at speed 1) and 1 kHz (Hopper-v4 at speed 8), off
and on alternating --repeats times per rate; each figure is the median over the repeats. Per run: zo's own CPU time (its /proc stat, children not
counted: the recorder is a thread of zo, the loop's three processes are its children), the
loop's hop latency and actuation error percentiles (zo's summary), and the recording's size
per simulated and per wall second. Run it on an idle machine.

Usage: .deps/venv/bin/python tools/bench/recording_bench.py [--seconds 20] [--repeats 3] [--rates "20 Hz,1 kHz"]
       [--zo target/release/zo] [--out DIR]
Prints a Markdown table and writes DIR/recording_bench.json.
"""
import argparse
import json
import os
import statistics
import subprocess
import time

RATES = {"20 Hz": ("HalfCheetah-v4", 1, 0.05), "1 kHz": ("Hopper-v4", 8, 0.001)}


def cpu_s(pid):
    """utime + stime of `pid` itself, in seconds (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except OSError:
        return None


def run(zo, env, speed, steps, mcap):
    cmd = [zo, "live", "--env", env, "--policy", "builtin", "--speed", str(speed), "--steps", str(steps), "--json"]
    if mcap:
        cmd += ["--mcap", mcap]
    started = time.monotonic()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last = 0.0
    while p.poll() is None:
        c = cpu_s(p.pid)
        last = c if c is not None else last
        time.sleep(0.05)
    out, err = p.communicate()
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {p.returncode}: {err}")
    s = json.loads(out)
    return {"cpu_s": last, "wall_s": time.monotonic() - started, "loop_wall_s": s.get("wall_s"),
            "hop_latency_us": s.get("hop_latency_us"), "actuation_error_us": s.get("actuation_error_us"),
            "deadline_misses": s.get("deadline_misses"), "steps": s.get("steps"),
            "mcap_bytes": os.path.getsize(mcap) if mcap else None}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="wall seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="off/on pairs per rate")
    ap.add_argument("--rates", default=",".join(RATES), help="comma-separated: " + ", ".join(RATES))
    ap.add_argument("--zo", default="target/release/zo")
    ap.add_argument("--out", default="/tmp/zo-recording-bench")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = {}
    for rate in args.rates.split(","):
        if rate not in RATES:
            raise SystemExit(f"--rates {rate}: not one of {', '.join(RATES)}")
        env, speed, period = RATES[rate]
        steps = int(round(args.seconds / period))
        mcap = os.path.join(args.out, f"{env}.mcap")
        pairs = [(run(args.zo, env, speed, steps, None), run(args.zo, env, speed, steps, mcap))
                 for _ in range(args.repeats)]
        med = statistics.median
        pick = lambda side, k: med(p[side][k] for p in pairs)
        pct = lambda side, k: {q: med(p[side][k][q] for p in pairs) for q in ("p50", "p99", "p999", "max")}
        summary = {side: {"cpu_s": pick(i, "cpu_s"), "loop_wall_s": pick(i, "loop_wall_s"),
                          "hop_latency_us": pct(i, "hop_latency_us"), "actuation_error_us": pct(i, "actuation_error_us"),
                          "deadline_misses": pick(i, "deadline_misses"),
                          "misses_per_minute": med(60 * p[i]["deadline_misses"] / p[i]["loop_wall_s"] for p in pairs)}
                   for i, side in enumerate(("off", "on"))}
        off, on = summary["off"], summary["on"]
        sim_s = steps * period * speed
        size = med(p[1]["mcap_bytes"] for p in pairs)
        rows[rate] = {"env": env, "speed": speed, "steps": steps, "repeats": args.repeats, "off": off, "on": on,
                      "runs": pairs,
                      "recorder_core_share": med((p[1]["cpu_s"] - p[0]["cpu_s"]) / p[1]["loop_wall_s"] for p in pairs),
                      "bytes_per_sim_s": size / sim_s, "bytes_per_wall_s": size / on["loop_wall_s"]}
    with open(os.path.join(args.out, "recording_bench.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("| rate | zo CPU off / on (s) | recorder, share of a core | hop p50 / p99 µs off → on | "
          "actuation error p50 / p99 µs off → on | MCAP per simulated s | per wall s |")
    print("|---|---|---|---|---|---|---|")
    for rate, r in rows.items():
        pct = lambda run, k: f"{run[k]['p50']:.1f} / {run[k]['p99']:.1f}"
        print(f"| {rate} | {r['off']['cpu_s']:.2f} / {r['on']['cpu_s']:.2f} | {100 * r['recorder_core_share']:.1f}% | "
              f"{pct(r['off'], 'hop_latency_us')} → {pct(r['on'], 'hop_latency_us')} | "
              f"{pct(r['off'], 'actuation_error_us')} → {pct(r['on'], 'actuation_error_us')} | "
              f"{r['bytes_per_sim_s'] / 1e3:.0f} kB | {r['bytes_per_wall_s'] / 1e3:.0f} kB |")
    # The goal: recording holds the actuation error's p99 and p99.9 within 1.5x and the
    # misses per minute within +20% of the same run without it.
    print()
    print("| rate | actuation error p99 µs off → on (×) | p99.9 µs off → on (×) | misses per minute off → on |")
    print("|---|---|---|---|")
    for rate, r in rows.items():
        a, b = r["off"]["actuation_error_us"], r["on"]["actuation_error_us"]
        ratio = lambda q: b[q] / a[q] if a[q] else float("inf")
        print(f"| {rate} | {a['p99']:.1f} → {b['p99']:.1f} (×{ratio('p99'):.2f}) | {a['p999']:.1f} → {b['p999']:.1f} "
              f"(×{ratio('p999'):.2f}) | {r['off']['misses_per_minute']:.1f} → {r['on']['misses_per_minute']:.1f} |")


if __name__ == "__main__":
    main()
