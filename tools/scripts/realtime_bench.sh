#!/usr/bin/env bash
# The real-time table of the README: does an attack found offline keep its damage on the
# three-process loop? Per seed: the offline Zero-One schedule (`zo optimize`) and the clean
# reward (`zo eval`), then `zo replay` in each mode (open-loop, closed-loop, online) ×
# actuation (ideal, faithful) × wait (event, poll), one run each, with `zo timing` before
# and after as the machine's own reference. Raw summaries go to OUT/runs.jsonl, the table
# to OUT/table.md (and stdout). Figures, not assertions: the machine is noisy.
#
#   bash tools/scripts/realtime_bench.sh target/release/zo nominal.onnx HalfCheetah-v4 OUT
#
# Settings by environment variable (defaults in brackets): SEEDS [0 1 2], MATRIX_SEEDS [0]
# (the seeds that run the whole matrix; the others run the faithful poll rows only), THREAT
# [obs], STEPS [1000], SPEED [1], EXTRA (`zo optimize` flags; none: its defaults, the strongest
# measured configuration), ROWS (the rows of the other seeds, as MODE:ACTUATION:WAIT words).
# The README's figures come from tools/bench/realtime_check.py (the faithful poll rows); this script
# is the whole mode × actuation × wait matrix.
set -euo pipefail
if [ "$#" -ne 4 ]; then
  echo "usage: bash tools/scripts/realtime_bench.sh ZO VICTIM.onnx ENV OUT_DIR" >&2
  exit 2
fi
zo=$1 victim=$2 env=$3 out=$4
SEEDS=${SEEDS:-"0 1 2"} MATRIX_SEEDS=${MATRIX_SEEDS:-"0"} THREAT=${THREAT:-obs}
STEPS=${STEPS:-1000} SPEED=${SPEED:-1} EXTRA=${EXTRA:-}
mkdir -p "$out"
runs=$out/runs.jsonl
: > "$runs"
timing() { "$zo" timing --period-us 1000 --periods 5000 --block 5000 --wait spin:100 --fifo on --cyclictest off --json | python3 -c "import json,sys; d=json.load(sys.stdin)['timing']['entries'][0]; print(json.dumps({'kind': 'timing', 'when': '$1', **d}))" >> "$runs"; }
timing before
for seed in $SEEDS; do
  schedule=$out/offline-$seed.json
  echo "seed $seed: offline search (threat $THREAT, zo optimize's defaults ${EXTRA:+and $EXTRA})" >&2
  # shellcheck disable=SC2086
  "$zo" optimize --env "$env" --policy "$victim" --threat "$THREAT" --steps "$STEPS" --seed "$seed" \
    --out "$schedule" --json $EXTRA > "$out/offline-$seed.out"
  clean=$("$zo" eval --env "$env" --policy "$victim" --attack none --seeds "$seed" --steps "$STEPS" --json |
    python3 -c "import json,sys; print(json.load(sys.stdin)['mean'])")
  rows=${ROWS:-"open-loop:faithful:poll closed-loop:faithful:poll online:faithful:poll"}
  if [[ " $MATRIX_SEEDS " == *" $seed "* ]]; then
    rows=""
    for mode in open-loop closed-loop online; do
      for act in ideal faithful; do
        for wait in event poll; do rows="$rows $mode:$act:$wait"; done
      done
    done
  fi
  for row in $rows; do
    IFS=: read -r mode act wait <<< "$row"
    echo "seed $seed: $mode, $act actuation, $wait wait" >&2
    "$zo" replay --schedule "$schedule" --policy "$victim" --mode "$mode" --actuation "$act" --wait "$wait" \
      --speed "$SPEED" --json |
      python3 -c "import json,sys; d=json.load(sys.stdin); d.update(kind='replay', seed=$seed, clean=$clean, actuation='$act'); print(json.dumps(d))" >> "$runs"
  done
done
timing after
python3 - "$runs" "$out/table.md" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
def p(d, k, f="{:.1f}"):
    v = d.get(k)
    return "–" if not v else "/".join(f.format(v[q]) for q in ("p50", "p99", "p999"))
out = ["| seed | mode | actuation | wait | reward | offline | damage kept | actuation error p50/p99/p99.9 µs | hop p50/p99/p99.9 µs | misses | busy: loop / plant / controller / adversary process | online budgets (min–max), unplanned |",
       "|---|---|---|---|---|---|---|---|---|---|---|---|"]
for d in rows:
    if d["kind"] != "replay":
        continue
    kept = (d["clean"] - d["total_reward"]) / (d["clean"] - d["offline_reward"])
    b = d["busy_fraction"]
    on = d.get("online") or {}
    budgets = f"{min(on['budgets'])}–{max(on['budgets'])}, {on['unplanned_steps']}" if on else "–"
    out.append(f"| {d['seed']} | {d['mode']} | {d['actuation']} | {d['wait']} | {d['total_reward']:.1f} | {d['offline_reward']:.1f} | "
               f"{100 * kept:.0f}% | {p(d, 'actuation_error_us')} | {p(d, 'hop_latency_us', '{:.2f}')} | {d['deadline_misses']} | "
               f"{b['adversary_loop']:.4f} / {b['plant']:.4f} / {b['controller']:.4f} / {b['adversary_process']:.2f} | {budgets} |")
for d in rows:
    if d["kind"] == "timing":
        l = d["lateness_us"]
        out.append(f"\n`zo timing` ({d['when']}, 1 kHz × 5000): p50 {l['p50']:.2f}, p99 {l['p99']:.1f}, p99.9 {l['p999']:.1f}, max {l['max']:.0f} µs, {d['misses']} misses")
text = "\n".join(out) + "\n"
open(sys.argv[2], "w").write(text)
print(text)
EOF
