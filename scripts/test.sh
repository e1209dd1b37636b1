#!/usr/bin/env bash
# Set up, then run the test suite serially and on 2 MPI ranks, build the docs (warnings
# are errors, so a broken reference or docstring fails), then ruff.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1 PRTE_MCA_rmaps_default_mapping_policy=:oversubscribe
.venv/bin/python -m pytest -q tests
mpirun -n 2 .venv/bin/python -m pytest -q -p no:cacheprovider tests
.venv/bin/python -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
if [ -x .venv/bin/ruff ] || .venv/bin/python -m pip install -q --disable-pip-version-check \
    -c .venv/constraints.txt ruff 2>/dev/null; then
  .venv/bin/ruff check fenics_triad tests demos meshes benchmarks docs
else
  echo "ruff could not be installed (no PyPI?): lint skipped"
fi
