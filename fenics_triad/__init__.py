"""fenics-triad: the microplane-triad model of knitted polymer composites in FEniCSx."""

import os

# Debian's SCOTCH 7 partitions with threads, and then need not give one mesh the same
# partition twice; one thread makes it repeatable, which
# a restart on several ranks needs. Read when a mesh is partitioned, so set before any is
os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")

from .errors import InputError, SolverStopped
from .model import (
    Effects,
    Parameters,
    TriadComposite,
    Triads,
    from_centreline,
    from_directions,
    load_parameters,
    plain_jersey,
)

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
