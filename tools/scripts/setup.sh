#!/usr/bin/env bash
# Fetches MuJoCo 3.17.0 (libmujoco + headers, from the PyPI `mujoco` wheel) and the
# gymnasium 1.4.0 MJCF models, verifies their sha256, and unpacks them into .deps/,
# which .cargo/config.toml points cargo at. With --venv it also builds the Python test
# venv (.deps/venv) holding the reference implementations the tests compare against.
#
# Idempotent: a second run only re-verifies checksums. Safe to interrupt: every step
# writes into a temporary folder and renames it into place.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
deps="$root/.deps"
want_venv=0
for arg in "$@"; do
  case "$arg" in
    --venv) want_venv=1 ;;
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "setup.sh: unknown argument '$arg' (expected --venv)" >&2; exit 2 ;;
  esac
done

MUJOCO_WHL=mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl
MUJOCO_SHA=d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874
GYM_WHL=gymnasium-1.4.0-py3-none-any.whl
GYM_SHA=1cb947c59e7c72d8eabb2c2274c00cd20948e69f8452a9ef4092223be24fdf0e
# Every MJCF model the pinned gymnasium wheel ships (a spec reaches each as `gymnasium:NAME.xml`).
MODELS="ant.xml half_cheetah.xml hopper.xml humanoid.xml humanoidstandup.xml inverted_double_pendulum.xml inverted_pendulum.xml point.xml pusher.xml pusher_v5.xml reacher.xml swimmer.xml walker2d.xml walker2d_v5.xml"

die() {
  local again="bash tools/scripts/setup.sh"
  [ "$want_venv" = 1 ] && again="$again --venv"
  echo "setup.sh: error: $*" >&2
  echo "setup.sh: fix: rm -rf '$deps' && $again" >&2
  exit 1
}

python=${PYTHON:-python3}
command -v "$python" >/dev/null || { echo "setup.sh: error: $python not found; install Python 3 with pip" >&2; exit 1; }

mkdir -p "$deps/wheels"
fetch() { # fetch WHEEL SHA PIP-SPEC
  local whl=$1 sha=$2 spec=$3
  if [ ! -f "$deps/wheels/$whl" ]; then
    echo "setup.sh: downloading $spec" >&2
    local tmp; tmp=$(mktemp -d "$deps/wheels/.dl.XXXXXX")
    # Pin the platform and interpreter so every machine gets the very same file.
    "$python" -m pip download --quiet --no-deps --only-binary=:all: \
      --python-version 3.11 --implementation cp --platform manylinux_2_28_x86_64 \
      -d "$tmp" "$spec" || { rm -rf "$tmp"; die "pip could not download $spec"; }
    [ -f "$tmp/$whl" ] || { rm -rf "$tmp"; die "pip fetched $(ls "$tmp") instead of $whl"; }
    mv "$tmp/$whl" "$deps/wheels/$whl"; rm -rf "$tmp"
  fi
  local got; got=$(sha256sum "$deps/wheels/$whl" | cut -d' ' -f1)
  [ "$got" = "$sha" ] || die "$deps/wheels/$whl has sha256 $got, expected $sha (corrupt or tampered download)"
}
fetch "$MUJOCO_WHL" "$MUJOCO_SHA" mujoco==3.17.0
fetch "$GYM_WHL" "$GYM_SHA" gymnasium==1.4.0

# The stamp records which verified wheels the unpacked files came from, and SHA256SUMS
# their checksums at unpack time; any mismatch (edited, deleted, half-copied) re-unpacks.
stamp="$MUJOCO_SHA $GYM_SHA $MODELS"
unpacked_ok() {
  [ "$(cat "$deps/mujoco/STAMP" 2>/dev/null || true)" = "$stamp" ] &&
    (cd "$deps/mujoco" && sha256sum --quiet --status -c SHA256SUMS 2>/dev/null)
}
if ! unpacked_ok; then
  echo "setup.sh: unpacking libmujoco, headers and MJCF models into $deps/mujoco" >&2
  tmp=$(mktemp -d "$deps/.mujoco.XXXXXX"); chmod 755 "$tmp"
  "$python" - "$deps/wheels/$MUJOCO_WHL" "$deps/wheels/$GYM_WHL" "$tmp" $MODELS <<'PY' || { rm -rf "$tmp"; die "unpacking failed"; }
import os, sys, zipfile
mj, gym, out, models = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
os.makedirs(f"{out}/lib"); os.makedirs(f"{out}/models")
with zipfile.ZipFile(mj) as z:
    for name in z.namelist():
        if name == "mujoco/libmujoco.so.3.17.0":
            with open(f"{out}/lib/libmujoco.so.3.17.0", "wb") as f:
                f.write(z.read(name))
        elif name.startswith("mujoco/include/") and not name.endswith("/"):
            dst = os.path.join(out, name[len("mujoco/"):])
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            with open(dst, "wb") as f:
                f.write(z.read(name))
with zipfile.ZipFile(gym) as z:
    for m in models:
        with open(f"{out}/models/{m}", "wb") as f:
            f.write(z.read(f"gymnasium/envs/mujoco/assets/{m}"))
PY
  # mujoco-rs links `-lmujoco`, which needs the unversioned name; the loader wants the soname.
  ln -s libmujoco.so.3.17.0 "$tmp/lib/libmujoco.so"
  soname=$(objdump -p "$tmp/lib/libmujoco.so.3.17.0" 2>/dev/null | awk '/SONAME/ {print $2}')
  if [ -n "$soname" ] && [ "$soname" != libmujoco.so.3.17.0 ]; then ln -s libmujoco.so.3.17.0 "$tmp/lib/$soname"; fi
  (cd "$tmp" && sha256sum lib/libmujoco.so.3.17.0 $(for m in $MODELS; do echo "models/$m"; done) > SHA256SUMS)
  echo "$stamp" > "$tmp/STAMP"
  rm -rf "$deps/mujoco"; mv "$tmp" "$deps/mujoco"
  unpacked_ok || die "files unpacked into $deps/mujoco do not match their checksums"
fi

if [ "$want_venv" = 1 ]; then
  venv="$deps/venv"
  req="$root/tests/references/requirements-test.txt"
  want="$(sha256sum "$req" | cut -d' ' -f1) $MUJOCO_SHA $GYM_SHA"
  if [ "$(cat "$venv/STAMP" 2>/dev/null || true)" != "$want" ]; then
    echo "setup.sh: building the Python reference venv in $venv" >&2
    rm -rf "$venv.tmp"
    "$python" -m venv "$venv.tmp" || die "python3 -m venv failed"
    "$venv.tmp/bin/python" -m pip install --quiet --disable-pip-version-check \
      "$deps/wheels/$MUJOCO_WHL" "$deps/wheels/$GYM_WHL" -r "$req" \
      || { rm -rf "$venv.tmp"; die "pip install into the test venv failed"; }
    echo "$want" > "$venv.tmp/STAMP"
    # Console-script shebangs would keep the .tmp path; we only ever run bin/python, which does not.
    rm -rf "$venv"; mv "$venv.tmp" "$venv"
  fi
fi
if [ "$want_venv" = 1 ]; then
  # Debian's reference programs for the timing tests: cyclictest (rt-tests) and stress-ng.
  # Without them (no root, no apt) those checks skip and say why.
  missing=""
  command -v cyclictest >/dev/null || missing="$missing rt-tests"
  command -v stress-ng >/dev/null || missing="$missing stress-ng"
  # GNU parallel: the sharded-report test runs the shards through it.
  command -v parallel >/dev/null || missing="$missing parallel"
  if [ -n "$missing" ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup.sh: installing$missing from Debian's packages" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q $missing >/dev/null 2>&1 ||
      { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q $missing >/dev/null 2>&1; } ||
      echo "setup.sh: warning: could not install$missing; the timing checks that need them skip" >&2
  fi
fi
echo "setup.sh: MuJoCo 3.17.0 ready in $deps/mujoco" >&2
