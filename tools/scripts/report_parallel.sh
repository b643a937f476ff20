#!/usr/bin/env bash
# The paper report on your own machines with GNU parallel: one shard per job slot,
# spread over ssh hosts, then one merge here.
#
#   bash tools/scripts/report_parallel.sh 8 host1,host2,host3,:     # 8 shards on three hosts and this one
#   bash tools/scripts/report_parallel.sh 2 :                       # 2 shards on this machine
#
# Every host needs this repository at the same path, built (`cargo build --release -p zo-tools
# -p plant_sim -p controller -p adversary`), and the ATLA release beside it
# (../shared/atla, or pass --atla in ZO_FLAGS). The shards' folders live on each host under
# $ZO_SHARDS (default results/paper-shards) and are fetched back with parallel's --return;
# a rerun resumes each shard. Extra report flags for every shard: $ZO_FLAGS.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
n=${1:?usage: $0 SHARDS HOSTS (comma-separated ssh logins, ':' is this machine)}
hosts=${2:-:}
repo=$(pwd)
zo=${ZO:-target/release/zo}
shards=${ZO_SHARDS:-results/paper-shards}
report=${ZO_REPORT:-results/paper-1500}
flags="--protocols design,paper ${ZO_FLAGS:-}"
mkdir -p "$shards"
seq 1 "$n" | parallel --will-cite --sshlogin "$hosts" --jobs 1 --workdir "$repo" \
  --return "$shards/shard-{}" \
  "mkdir -p $shards && $zo report paper $flags --shard {}/$n --threads 2 --out $shards/shard-{} \$( [ -f $shards/shard-{}/settings.json ] && echo --resume )"
"$zo" report merge "$shards"/shard-* --out "$report"
