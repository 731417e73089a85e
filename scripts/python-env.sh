#!/usr/bin/env bash
# Create (idempotently) one of the project's Python virtual environments and install its
# pinned requirements into it. Quiet when the environment is already up to date.
#
# Usage: scripts/python-env.sh            # .venv: scripts/requirements.txt (pinocchio, numpy)
#        scripts/python-env.sh torch      # .venv-torch: scripts/torch-requirements.txt (PyTorch,
#                                         # the reference of `kite bench plugin --python`; ~7 GB,
#                                         # since PyPI's Linux wheel brings the CUDA runtime)
#        PYTHON=python3.11 scripts/python-env.sh
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
case "${1:-}" in
    "") REQ="$ROOT/scripts/requirements.txt"; VENV="$ROOT/.venv"; CHECK="import pinocchio, numpy"
        VERSIONS='import pinocchio, numpy; print("pinocchio", pinocchio.__version__, "numpy", numpy.__version__)' ;;
    torch) REQ="$ROOT/scripts/torch-requirements.txt"; VENV="$ROOT/.venv-torch"; CHECK="import torch, safetensors"
        VERSIONS='import torch; print("torch", torch.__version__)' ;;
    *) echo "python-env.sh: error: unknown environment '$1' (expected nothing or 'torch')" >&2; exit 1 ;;
esac
STAMP="$VENV/.kite-requirements.sha256"
PYTHON="${PYTHON:-python3}"

die() { echo "python-env.sh: error: $*" >&2; exit 1; }

[ -f "$REQ" ] || die "missing $REQ"
command -v sha256sum >/dev/null 2>&1 || die "sha256sum not found"
WANT="$(sha256sum "$REQ" | cut -d' ' -f1)"

if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ]; then
    exit 0
fi

command -v "$PYTHON" >/dev/null 2>&1 || die "'$PYTHON' not found (set PYTHON=...)"
if [ ! -x "$VENV/bin/python" ]; then
    echo "python-env.sh: creating $VENV"
    "$PYTHON" -m venv "$VENV" || die "could not create virtual environment at $VENV"
fi

echo "python-env.sh: installing $(basename "$REQ") into $VENV"
"$VENV/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip \
    || die "could not upgrade pip in $VENV"
"$VENV/bin/python" -m pip install --disable-pip-version-check -q -r "$REQ" \
    || die "pip install -r $REQ failed"
"$VENV/bin/python" -c "$CHECK" \
    || die "installed packages do not import"

rm -f "$STAMP"
printf '%s\n' "$WANT" > "$STAMP"
echo "python-env.sh: ready ($("$VENV/bin/python" -c "$VERSIONS"))"
