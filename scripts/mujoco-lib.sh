#!/usr/bin/env bash
# Put the MuJoCo 3.17.0 C library (idempotently) where the build finds it.
#
# mujoco-rs 7.x binds MuJoCo 3.17.0 and links libmujoco.so dynamically from the
# directory named by MUJOCO_DYNAMIC_LINK_DIR (.cargo/config.toml points it at
# .deps/mujoco/, relative to the project). The library ships in the PyPI wheel
# mujoco==3.17.0: this script downloads that wheel (no dependencies, from PyPI
# only) into .deps/wheels/, extracts mujoco/libmujoco.so.3.17.0 from it into
#   .deps/mujoco/libmujoco.so.3.17.0
# and adds the symlink libmujoco.so -> libmujoco.so.3.17.0. kite-core's build.rs
# bakes .deps/mujoco into the binaries' rpath. Nothing is committed.
#
# Usage: scripts/mujoco-lib.sh   (uses .venv/bin/python when present, else python3; or PYTHON=...)
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
DEPS="$ROOT/.deps"
WHEELS="$DEPS/wheels"
LIBDIR="$DEPS/mujoco"
VERSION="3.17.0"
LIB="libmujoco.so.$VERSION"
# The wheel is only a carrier of the C library; any CPython tag of this
# platform holds the same libmujoco.so.3.17.0.
PYVER="3.11"
PLATFORM="manylinux_2_28_x86_64"

die() { echo "mujoco-lib.sh: error: $*" >&2; exit 1; }

if [ -f "$LIBDIR/$LIB" ] && [ -L "$LIBDIR/libmujoco.so" ] && [ "$(readlink "$LIBDIR/libmujoco.so")" = "$LIB" ]; then
    exit 0
fi

if [ -z "${PYTHON:-}" ]; then
    if [ -x "$ROOT/.venv/bin/python" ]; then PYTHON="$ROOT/.venv/bin/python"; else PYTHON=python3; fi
fi
command -v "$PYTHON" >/dev/null 2>&1 || die "'$PYTHON' not found (install Python 3 or set PYTHON=...)"

mkdir -p "$WHEELS" "$LIBDIR"
shopt -s nullglob
wheels=("$WHEELS"/mujoco-"$VERSION"-*.whl)
if [ ${#wheels[@]} -eq 0 ]; then
    echo "mujoco-lib.sh: downloading the mujoco==$VERSION wheel ($PLATFORM) into $WHEELS"
    "$PYTHON" -m pip download --disable-pip-version-check -q --no-deps --only-binary=:all: \
        --python-version "$PYVER" --platform "$PLATFORM" -d "$WHEELS" "mujoco==$VERSION" \
        || die "pip download mujoco==$VERSION failed (is PyPI reachable?)"
    wheels=("$WHEELS"/mujoco-"$VERSION"-*.whl)
fi
[ ${#wheels[@]} -ge 1 ] || die "no mujoco-$VERSION wheel in $WHEELS after download"
WHEEL="${wheels[0]}"

echo "mujoco-lib.sh: extracting $LIB from $(basename "$WHEEL")"
"$PYTHON" - "$WHEEL" "mujoco/$LIB" "$LIBDIR/$LIB" <<'PY' || die "extraction failed"
import os, sys, zipfile
wheel, member, dest = sys.argv[1:4]
with zipfile.ZipFile(wheel) as zf:
    try:
        data = zf.read(member)
    except KeyError:
        sys.exit(f"{member} is not in {wheel}")
tmp = dest + ".tmp"
with open(tmp, "wb") as f:
    f.write(data)
os.chmod(tmp, 0o755)
os.replace(tmp, dest)
PY
ln -sfn "$LIB" "$LIBDIR/libmujoco.so"
echo "mujoco-lib.sh: $LIBDIR/$LIB ready"
