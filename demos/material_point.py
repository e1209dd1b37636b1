# # Material point: uniaxial load-unload paths of the microplane-triad model
#
# This demo drives one material point, as MFront's MTest does, through the same UFL
# the finite-element forms assemble. It illustrates how to:
#
# - read Table I (`fenics_triad.load_parameters`),
# - follow a uniaxial-stress path with irreversible damage
#   (`fenics_triad.model.material_point.uniaxial_stress_path`),
# - see PDMS alone, a yarn along its axis and the composite along x and y.
#
# Run with `python demos/material_point.py [OUT]`.

import sys
from pathlib import Path

from fenics_triad.model.point_demo import run

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/point")
results = run(out)

# Unloading follows the damaged secant: after a cycle the reloading branch of PDMS
# returns along the reduced stiffness (1 - omega_m) C^mat, eq. (14).
