#!/usr/bin/env bash
# The issue-4 strength study on the paper's HalfCheetah Nominal victim (ATLA release):
# ε = 0.15, τ = 20, budget 1500, seeds 0..9, one JSON line per run in $OUT/runs.jsonl.
# Usage: tools/strength_study.sh ZO_BINARY NOMINAL.onnx OUT_DIR [CONFIG...]
# A CONFIG is THREAT:OPTIMIZER:PGD, e.g. obs:sracos:directional (default: the full set).
set -euo pipefail
zo=$1 policy=$2 out=$3
shift 3
configs=("$@")
[ ${#configs[@]} -gt 0 ] || configs=(obs:sracos:directional time:sracos:targeted obs+time:sracos:directional \
  obs:cem:directional obs:sracos:targeted obs:cem:targeted time:cem:targeted obs+time:cem:directional)
mkdir -p "$out"
for cfg in "${configs[@]}"; do
  IFS=: read -r threat optimizer pgd <<< "$cfg"
  for seed in 0 1 2 3 4 5 6 7 8 9; do
    name="$threat-$optimizer-$pgd-seed$seed"
    [ -f "$out/$name.json" ] && continue
    "$zo" optimize --env HalfCheetah-v4 --policy "$policy" --threat "$threat" --optimizer "$optimizer" --pgd "$pgd" \
      $([ "$threat" = time ] || echo --eps 0.15) --tau 20 --budget 1500 --seed "$seed" --out "$out/$name.json" --json >> "$out/runs.jsonl"
  done
done
