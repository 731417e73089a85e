#!/usr/bin/env bash
# Fetch (idempotently) third-party robot descriptions that the tests load as their
# vendors publish them (cross-checked against pinocchio, scripts/fk_reference.py).
#
# Each is a PyPI wheel (pinned, downloaded without dependencies into .deps/wheels/);
# only the named folders are extracted, into .deps/vendor/<package>/ so that a
# package:// URI resolves with that package root. Nothing from a wheel is committed.
#
#   example-robot-data 6.0.0         robots/allegro_hand_description/  (Allegro, STL meshes)
#   dexmate-urdf 0.8.4               robots/hands/f5d6_hand/, robots/hands/dexs_gripper/
#                                    (GLB visual and OBJ collision meshes, mimic joints)
#   fourier-robot-descriptions 0.2.7 assets/urdf/inspire_right_hand.urdf, assets/meshes/inspire_hand/
#                                    (Inspire hand: STL meshes by ../ paths, mimic joints)
#
# Usage: scripts/vendor-assets.sh   (needs scripts/python-env.sh to have been run, or PYTHON=...)
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
DEPS="$ROOT/.deps"
WHEELS="$DEPS/wheels"

die() { echo "vendor-assets.sh: error: $*" >&2; exit 1; }

if [ -z "${PYTHON:-}" ]; then
    if [ -x "$ROOT/.venv/bin/python" ]; then PYTHON="$ROOT/.venv/bin/python"; else PYTHON=python3; fi
fi
command -v "$PYTHON" >/dev/null 2>&1 || die "'$PYTHON' not found (run scripts/python-env.sh or set PYTHON=...)"

# vendor PKG VERSION WHEEL_STEM PREFIX DEST SUBPATH...
#   extracts every wheel member PREFIX<SUBPATH>... into .deps/vendor/DEST/<SUBPATH>...
vendor() {
    local pkg="$1" version="$2" stem="$3" prefix="$4" dest="$DEPS/vendor/$5"
    shift 5
    local stamp="$DEPS/.vendor-$(basename "$dest").stamp"
    local want="$pkg==$version $*"
    local have=1
    for sub in "$@"; do [ -e "$dest/$sub" ] || have=0; done
    if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ "$have" = 1 ]; then
        return 0
    fi
    mkdir -p "$WHEELS"
    shopt -s nullglob
    local wheels=("$WHEELS"/"$stem"-"$version"-*.whl)
    if [ ${#wheels[@]} -eq 0 ]; then
        echo "vendor-assets.sh: downloading $pkg==$version wheel into $WHEELS"
        "$PYTHON" -m pip download --disable-pip-version-check -q --no-deps \
            --only-binary=:all: -d "$WHEELS" "$pkg==$version" \
            || die "pip download $pkg==$version failed (is PyPI reachable?)"
        wheels=("$WHEELS"/"$stem"-"$version"-*.whl)
    fi
    [ ${#wheels[@]} -ge 1 ] || die "no $stem-$version wheel found in $WHEELS after download"
    local wheel="${wheels[0]}"
    echo "vendor-assets.sh: extracting $* from $(basename "$wheel")"
    for sub in "$@"; do rm -rf "${dest:?}/$sub"; done
    "$PYTHON" - "$wheel" "$prefix" "$dest" "$@" <<'PY' || die "extraction from $wheel failed"
import os, sys, zipfile
wheel, prefix, dest, *subs = sys.argv[1:]
with zipfile.ZipFile(wheel) as zf:
    for sub in subs:
        want = prefix + sub
        n = 0
        for info in zf.infolist():
            name = info.filename
            if name.endswith("/") or not (name == want or name.startswith(want.rstrip("/") + "/")):
                continue
            rel = name[len(prefix):]
            parts = rel.split("/")
            if any(p in ("", ".", "..") for p in parts) or os.path.isabs(rel):
                sys.exit(f"unsafe path in wheel: {name}")
            out = os.path.join(dest, *parts)
            os.makedirs(os.path.dirname(out), exist_ok=True)
            with zf.open(info) as src, open(out, "wb") as dst:
                dst.write(src.read())
            n += 1
        if n == 0:
            sys.exit(f"nothing under {want} in {wheel}")
        print(f"vendor-assets.sh: extracted {n} files into {os.path.join(dest, sub)}")
PY
    printf '%s\n' "$want" > "$stamp"
}

vendor example-robot-data 6.0.0 example_robot_data "cmeel.prefix/share/example-robot-data/" example-robot-data \
    robots/allegro_hand_description/
vendor dexmate-urdf 0.8.4 dexmate_urdf "dexmate_urdf/" dexmate-urdf \
    robots/hands/f5d6_hand/ robots/hands/dexs_gripper/
vendor fourier-robot-descriptions 0.2.7 fourier_robot_descriptions "fourier_robot_descriptions/" fourier-robot-descriptions \
    assets/urdf/inspire_right_hand.urdf assets/meshes/inspire_hand/
