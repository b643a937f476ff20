#!/usr/bin/env bash
# The test command (README, .ci/run): installs MuJoCo and the Python reference venv if
# they are missing, then runs every test of the workspace and closes with one summary
# line ("tests: N passed, N failed, N skipped"). A test whose reference (the venv, the ATLA
# release, SafeRL, stress-ng, cyclictest, GNU parallel) is absent records itself in the skip
# log (zo_tests::skip) and counts as skipped, not passed; under CI=true it fails instead.
# Extra arguments go to `cargo test`
# (e.g. `bash tools/scripts/test.sh -p plant_sim`).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$root"
bash tools/scripts/setup.sh --venv
# A fresh debug build of every test binary takes ~2.5 GB (line tables only; see Cargo.toml).
free_kb=$(df -Pk "$root" | awk 'NR == 2 { print $4 }')
if [ "${free_kb:-0}" -lt 4000000 ]; then
  echo "test.sh: warning: only $((free_kb / 1024)) MB free under $root; the build needs ~2.5 GB" >&2
fi
# A CI machine builds once from a fresh clone: incremental caches (~0.7 GB of target/)
# would never be read again.
case "${CI:-}" in "" | 0 | false) ;; *) export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}" ;; esac
if [ "$#" -eq 0 ]; then set -- --workspace; fi
log=$(mktemp)
skips=$(mktemp)
trap 'rm -f "$log" "$skips"' EXIT
export ZO_SKIP_LOG="$skips"
status=0
cargo test "$@" 2>&1 | tee "$log" || status=$?
# cargo prints one "test result" line per test binary; the last is often an empty doc-test
# run, so sum them all for the closing line.
# libtest counts a skipped test as passed; the skip log says which those were.
sed 's/^/skipped: /' "$skips"
# A test counts once (by its name, the line's first word), whichever of its parts skipped.
n_skipped=$(sed 's/[ :(].*//' "$skips" | sort -u | wc -l)
awk -v k="$n_skipped" '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i; if ($(i+1) ~ /^ignored/) s += $i } }
     END { printf "tests: %d passed, %d failed, %d skipped\n", p - k, f, s + k }' "$log"
exit "$status"
