#!/usr/bin/env bash
# The test command (README, .ci/run): installs MuJoCo and the Python reference venv if
# they are missing, then runs every test of the workspace. Extra arguments go to
# `cargo test` (e.g. `bash tools/test.sh -p plant_sim`).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bash tools/setup.sh --venv
if [ "$#" -eq 0 ]; then set -- --workspace; fi
exec cargo test "$@"
