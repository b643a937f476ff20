#!/usr/bin/env bash
# Builds the C ABI (libzo_controller.so) and the example controller beside it:
#   bash examples/controllers/c/build.sh [TARGET_DIR]   (default target/release)
# The library is looked up next to the binary at run time (rpath $ORIGIN), so the binary
# runs from anywhere once built.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
out="${1:-$root/target/release}"
if [ "$out" = "$root/target/release" ]; then
  (cd "$root" && cargo build --release -q -p zo-controller-c)
fi
[ -f "$out/libzo_controller.so" ] || { echo "build.sh: $out/libzo_controller.so is missing (cargo build -p zo-controller-c)" >&2; exit 1; }
cc -O2 -Wall -Wextra -Werror -I "$root/controller/c_abi/include" "$here/linear_hopper.c" \
  -L "$out" -lzo_controller -Wl,-rpath,'$ORIGIN' -o "$out/linear_hopper"
echo "$out/linear_hopper"
