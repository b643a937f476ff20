#!/usr/bin/env python3
"""Soak test of the real-time loop: the three processes (plant_sim, controller, adversary)
run by `zo live` at a 1 kHz control rate (Hopper-v4, ΔT = 8 ms, at speed 8) for SECONDS
with an MCAP, then the run is checked, independently of zo:

- every stream's messages, read back with the official `mcap` reader, carry consecutive
  sequence numbers (the payload's `seq` and the MCAP record's own `sequence`): nothing
  lost, nothing repeated; the per-topic counts match the steps run; the summary is there;
- every process's memory stays flat: its anonymous resident memory (RssAnon from /proc,
  which leaves out the shared-memory segments and file pages; sampled every 2 s) may not
  grow by more than --max-growth-kib between the first sample after the warm-up (the first
  10 s or 15 % of the run, whichever is longer) and the last sample before the end;
- the episode ran all its steps.

Usage: .deps/venv/bin/python tools/bench/soak.py [--seconds 600] [--out DIR] [--zo target/release/zo]
Prints one JSON object (also written to DIR/soak.json); exits 1 if a check fails.
"""
import argparse
import json
import os
import subprocess
import sys
import time

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

PROCESSES = ("zo", "plant_sim", "controller", "adversary")
SCENE_HZ = 30.0  # zo's default --scene-hz


def children(pid):
    """The pids whose parent is `pid` (one level: zo's three processes)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid:
                    out.append(int(entry))
            except OSError:
                pass
    return out


def rss_kib(pid, field="RssAnon"):
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def name_of(pid):
    try:
        with open(f"/proc/{pid}/comm") as f:
            return f.read().strip()
    except OSError:
        return None


def seq_of(schema, channel, data, decoders):
    """The payload's `seq`, if it has one: protobuf (zo-recording/2) or JSON (older files)."""
    if channel.message_encoding == "json":
        value = json.loads(data)
        return value.get("seq") if isinstance(value, dict) else None
    if channel.topic not in decoders:
        decoders[channel.topic] = DecoderFactory().decoder_for(channel.message_encoding, schema)
    message = decoders[channel.topic](data)
    return message.seq if "seq" in message.DESCRIPTOR.fields_by_name else None


def check_mcap(path, steps):
    """Per topic: message count, payload seq gaps and repeats, MCAP sequence gaps."""
    topics, decoders = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = topics.setdefault(channel.topic, {"count": 0, "seq_gaps": 0, "seq_repeats": 0,
                                                  "record_sequence_gaps": 0, "first_seq": None, "last_seq": None})
            t["count"] += 1
            if t.get("_record") is not None and message.sequence != t["_record"] + 1:
                t["record_sequence_gaps"] += 1
            t["_record"] = message.sequence
            seq = seq_of(schema, channel, message.data, decoders)
            if seq is not None:
                if t["last_seq"] is not None:
                    if seq == t["last_seq"]:
                        t["seq_repeats"] += 1
                    elif seq != t["last_seq"] + 1:
                        t["seq_gaps"] += 1
                if t["first_seq"] is None:
                    t["first_seq"] = seq
                t["last_seq"] = seq
    for t in topics.values():
        t.pop("_record", None)
    # The plant publishes its initial state too: state and request are steps + 1. The robot's
    # poses are written at display rate (zo's --scene-hz, 30 a wall second), not every step.
    expected = {"/plant/state": steps + 1, "/adversary/request": steps + 1,
                "/adversary/observation": steps, "/controller/action": steps, "/timing": steps}
    return {"summary": summary is not None and summary.statistics is not None, "topics": topics,
            "expected_counts": expected}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--out", default="/tmp/zo-soak")
    ap.add_argument("--zo", default="target/release/zo")
    ap.add_argument("--max-growth-kib", type=int, default=2048,
                    help="the most any process's RssAnon may grow after the warm-up (KiB)")
    args = ap.parse_args()
    steps = int(round(args.seconds * 1000))  # 8 ms periods at speed 8: 1 ms of wall time each
    os.makedirs(args.out, exist_ok=True)
    mcap = os.path.join(args.out, "soak.mcap")
    cmd = [args.zo, "live", "--env", "Hopper-v4", "--policy", "builtin", "--steps", str(steps), "--speed", "8",
           "--mcap", mcap, "--json"]
    started = time.monotonic()
    live = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = []
    while live.poll() is None:
        pids = [live.pid] + children(live.pid)
        row = {"t_s": round(time.monotonic() - started, 1)}
        for pid in pids:
            name, rss = name_of(pid), rss_kib(pid)
            if name in PROCESSES and rss is not None:
                row[name] = rss
        samples.append(row)
        time.sleep(2.0)
    out, err = live.communicate()
    wall = time.monotonic() - started
    failures = []
    if live.returncode != 0:
        print(err, file=sys.stderr)
        failures.append(f"zo live exited {live.returncode}")
        result = {}
    else:
        result = json.loads(out)
    report = {"command": " ".join(cmd), "seconds": args.seconds, "steps_asked": steps, "wall_s": round(wall, 1),
              "live": {k: result.get(k) for k in ("steps", "terminated", "deadline_misses", "wall_s", "bit_identical",
                                                  "hop_latency_us", "actuation_error_us")},
              "mcap_bytes": os.path.getsize(mcap) if os.path.exists(mcap) else None}
    # RssAnon: the first sample with every process up after the warm-up, and the last one
    # before the run's end (which writes its outputs).
    warm_up = max(10.0, 0.15 * args.seconds)
    full = [s for s in samples if all(p in s for p in PROCESSES)]
    steady = [s for s in full if s["t_s"] >= warm_up][:-1] or full
    report["rss_samples_kib"] = samples
    if len(steady) >= 2:
        first, last = steady[0], steady[-1]
        report["rss_kib"] = {p: {"start": first[p], "end": last[p], "growth": last[p] - first[p]} for p in PROCESSES}
        report["rss_window_s"] = [first["t_s"], last["t_s"]]
        for p in PROCESSES:
            growth = last[p] - first[p]
            if growth > args.max_growth_kib:
                failures.append(f"{p}: RssAnon grew by {growth} KiB in {last['t_s'] - first['t_s']:.0f} s "
                                f"(at most {args.max_growth_kib})")
    else:
        failures.append("too few memory samples (the run ended within seconds)")
    if result:
        if result.get("steps") != steps:
            failures.append(f"ran {result.get('steps')} of {steps} steps")
        m = check_mcap(mcap, steps)
        report["mcap"] = m
        if not m["summary"]:
            failures.append("the MCAP has no summary")
        for topic, want in m["expected_counts"].items():
            got = m["topics"].get(topic, {}).get("count", 0)
            if got != want:
                failures.append(f"{topic}: {got} messages, expected {want}")
        poses = m["topics"].get("/plant/transforms", {}).get("count", 0)
        most = int(SCENE_HZ * float(result.get("wall_s") or wall)) + 5
        if not 1 <= poses <= most:
            failures.append(f"/plant/transforms: {poses} messages, expected 1..{most} at {SCENE_HZ} a second")
        for topic, t in m["topics"].items():
            for k in ("seq_gaps", "seq_repeats", "record_sequence_gaps"):
                if t[k]:
                    failures.append(f"{topic}: {t[k]} {k.replace('_', ' ')}")
    report["failures"] = failures
    with open(os.path.join(args.out, "soak.json"), "w") as f:
        json.dump(report, f, indent=1)
    print(json.dumps(report))
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
