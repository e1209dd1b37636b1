#!/usr/bin/env bash
# Set up fenics-triad on Debian 12 (dolfinx 0.5.2) or Debian 13 (dolfinx 0.9.0).
# Idempotent: installs Debian's FEniCSx stack with apt only when something is missing,
# makes .venv from /usr/bin/python3 with system site packages (Debian's dolfinx imports
# only there) and installs the package editable with its test extras.
# The package list lives in scripts/debian-packages.txt (the Dockerfile reads it too).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
pkgs=$(grep -v '^\s*#' scripts/debian-packages.txt)
missing=()
for p in $pkgs; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import dolfinx" 2>/dev/null; then
  rm -rf .venv
  /usr/bin/python3 -m venv --system-site-packages .venv
fi
# pip must not replace the numpy Debian's petsc4py and dolfinx are built against.
.venv/bin/python - > .venv/constraints.txt <<'PY'
import numpy
print(f"numpy=={numpy.__version__}")
PY
stamp=.venv/.fenics-triad-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || ! [ -x .venv/bin/fenics-triad ]; then
  PIP_CONSTRAINT="$here/.venv/constraints.txt" .venv/bin/python -m pip install -q \
    --disable-pip-version-check --no-build-isolation -e ".[test]"
  touch "$stamp"
fi
# Field pictures need pyvista (VTK wheels render off-screen without X). Optional: where
# PyPI is not reachable the pictures are skipped, with a message, and nothing else changes.
if ! .venv/bin/python -c "import pyvista" 2>/dev/null; then
  PIP_CONSTRAINT="$here/.venv/constraints.txt" .venv/bin/python -m pip install -q \
    --disable-pip-version-check "pyvista>=0.43" 2>/dev/null \
    || echo "setup: pyvista could not be installed (no PyPI?): field pictures skipped"
fi
