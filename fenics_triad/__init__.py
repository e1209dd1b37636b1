"""fenics-triad: the microplane-triad model of knitted polymer composites in FEniCSx."""

from .constitutive import Effects, TriadComposite
from .errors import InputError, SolverStopped
from .knit import Triads, from_centreline, from_directions, plain_jersey
from .parameters import Parameters, load_parameters

__all__ = [
    "Effects",
    "InputError",
    "Parameters",
    "SolverStopped",
    "TriadComposite",
    "Triads",
    "from_centreline",
    "from_directions",
    "load_parameters",
    "plain_jersey",
]
__version__ = "0.1.0"
