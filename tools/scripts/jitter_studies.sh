#!/usr/bin/env bash
# The jitter-tolerance studies committed under docs/results/jitter/ (`zo study jitter`):
# the built-in victims, and the paper's Nominal networks (ATLA release, imported with
# `zo import-atla`) under both protocols. Usage: bash tools/scripts/jitter_studies.sh [ZO] [VICTIMS]
# with ZO the zo binary (default target/release/zo) and VICTIMS the folder holding
# nominal.onnx (HalfCheetah), nominal-hopper.onnx, nominal-walker.onnx, nominal-ant.onnx.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
zo=${1:-target/release/zo}
v=${2:-/tmp/v}
out=docs/results/jitter
for env in HalfCheetah-v4 Hopper-v4 DubinsRejoin; do
  "$zo" study jitter --env "$env" --out "$out/builtin-${env%%-*}" --title "Jitter tolerance: built-in $env victim"
done
for pair in HalfCheetah-v4:nominal Hopper-v4:nominal-hopper Walker2d-v4:nominal-walker Ant-v4:nominal-ant; do
  env=${pair%%:*}; net=${pair##*:}
  for protocol in design paper; do
    "$zo" study jitter --env "$env" --policy "$v/$net.onnx" --protocol "$protocol" \
      --out "$out/nominal-${env%%-*}-$protocol" --title "Jitter tolerance: paper's Nominal $env ($protocol protocol)"
  done
done
