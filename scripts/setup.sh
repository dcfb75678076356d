#!/usr/bin/env bash
# Installs what heapfoam needs on a Debian machine: OpenFOAM (Debian's `openfoam`, v1912)
# and a virtual environment .venv with the package and its test tools. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v pimpleFoam >/dev/null 2>&1; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "setup: installing Debian's openfoam"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq openfoam >/dev/null
fi

python=${PYTHON:-python3}
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
    echo "setup: heapfoam needs Python 3.11 or newer ($python is $("$python" -V 2>&1))" >&2
    exit 1
}
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[dev]'
touch .venv/.installed
echo "setup: done ($(.venv/bin/heapfoam --version 2>/dev/null || echo heapfoam installed))"
