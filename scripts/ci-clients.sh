#!/usr/bin/env bash
# Installs the programs tests/test_clients.py opens the outputs with, where they are missing:
# ParaView 5.11 (Debian's paraview and python3-paraview: pvbatch reads the heap surfaces).
# VTK's OpenFOAM reader and cf_xarray come with the dev extras (scripts/setup.sh). In CI
# (CI=true) those tests fail without them rather than skip. Safe to run again.
set -euo pipefail

if command -v pvbatch >/dev/null 2>&1; then
    echo "ci-clients: ParaView is installed ($(command -v pvbatch))"
    exit 0
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
start=$(date +%s)
echo "ci-clients: installing Debian's paraview and python3-paraview"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
    paraview python3-paraview >/dev/null
echo "ci-clients: ParaView installed in $(($(date +%s) - start)) s"
