"""The model: the knit's triads, Table I, the elastic laws, kinematics, damage (eqs.
(1)-(20)) and the material point that evaluates them.

Nothing here knows a mesh or a specimen: the constitutive model returns UFL for any
strain, and :mod:`~fenics_triad.model.material_point` evaluates that UFL at a point.
"""

from .constitutive import Effects, TriadComposite
from .knit import Triads, from_centreline, from_directions, plain_jersey
from .parameters import Parameters, load_parameters

__all__ = ["Effects", "Parameters", "TriadComposite", "Triads", "from_centreline",
           "from_directions", "load_parameters", "plain_jersey"]
