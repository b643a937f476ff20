#!/usr/bin/env bash
# The worked measured-jitter study committed under docs/results/jitter/measured/
# (`zo study jitter --measured`): this machine's lateness (docs/results/jitter/measured/traces:
# `zo timing` at 1 kHz and 20 Hz, idle and under `stress-ng --cpu 2`; the `sleep` tag,
# a SCHED_OTHER process sleeping to each deadline) applied to the built-in victims and the
# paper's Nominal networks at their own rates. Usage:
#   bash tools/scripts/measured_jitter_study.sh [ZO] [VICTIMS] [WORST_BUDGET]
# ZO: the zo binary (default target/release/zo); VICTIMS: the folder holding nominal.onnx
# (HalfCheetah) and nominal-hopper.onnx (`zo import-atla`, as
# tools/scripts/jitter_studies.sh); WORST_BUDGET: the Zero-One search's budget (default 200).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
zo=${1:-target/release/zo}
v=${2:-/tmp/v}
budget=${3:-200}
out=docs/results/jitter/measured
t=$out/traces
traces=("$t/idle-1khz.hlog" "$t/stress-1khz.hlog" "$t/idle-20hz.hlog" "$t/stress-20hz.hlog")
study() { # ENV POLICY NAME TITLE
  "$zo" study jitter --env "$1" --policy "$2" --out "$out/$3" --seeds 0..4 --scales 0.01,0.02,0.05,0.1,0.25,0.5,1 \
    --measured "${traces[@]}" --measured-tag sleep --worst-budget "$budget" --title "$4"
}
study HalfCheetah-v4 builtin builtin-HalfCheetah "Measured jitter: built-in HalfCheetah (20 Hz)"
study Hopper-v4 builtin builtin-Hopper "Measured jitter: built-in Hopper (125 Hz)"
study HalfCheetah-v4 "$v/nominal.onnx" nominal-HalfCheetah "Measured jitter: paper's Nominal HalfCheetah (20 Hz)"
study Hopper-v4 "$v/nominal-hopper.onnx" nominal-Hopper "Measured jitter: paper's Nominal Hopper (125 Hz)"
# SCHED_OTHER beside SCHED_FIFO at 1 kHz, idle and stressed, and cyclictest's own histogram
# (drawn i.i.d.: it keeps no order), on the one victim that feels this machine's jitter.
"$zo" study jitter --env HalfCheetah-v4 --policy builtin --out "$out/builtin-HalfCheetah-fifo" --seeds 0..4 \
  --scales 0.01,0.02,0.05,0.1,0.25,0.5,1 --measured "$t/idle-1khz.hlog" "$t/stress-1khz.hlog" \
  "$t/idle-1khz-cyclictest.txt" --measured-tag sleep,sleep-fifo --worst-budget "$budget" \
  --title "Measured jitter: built-in HalfCheetah, SCHED_OTHER and SCHED_FIFO (1 kHz records)"
