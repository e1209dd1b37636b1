"""Elastic stiffness of the constituents: isotropic PDMS (3), transversely isotropic yarn.

Stiffnesses are numpy arrays in the triad's local frame (n, m, l) with tensorial
shear strains: sigma_{N,M,L} = C_normal @ eps_{N,M,L}, sigma_MN = 2 G_12 eps_MN,
sigma_LN = 2 G_12 eps_LN, sigma_ML = 2 G_23 eps_ML.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import ufl

from .parameters import Isotropic, TransverselyIsotropic

__all__ = ["LocalStiffness", "isotropic_stress", "transversely_isotropic"]


def isotropic_stress(mat: Isotropic, eps):
    """Eq. (3): sigma^mat,el = C^mat : eps = lambda tr(eps) I + 2 mu eps (3 x 3 UFL)."""
    lmbda = mat.E * mat.nu / ((1 + mat.nu) * (1 - 2 * mat.nu))
    mu = mat.E / (2 * (1 + mat.nu))
    return lmbda * ufl.tr(eps) * ufl.Identity(3) + 2 * mu * eps


@dataclasses.dataclass(frozen=True)
class LocalStiffness:
    """A transversely isotropic stiffness in the triad frame (axis 1 = n)."""

    normal: np.ndarray  # 3 x 3 block acting on (eps_N, eps_M, eps_L)
    G_12: float  # n-m and n-l shear
    G_23: float  # m-l shear

    def voigt(self) -> np.ndarray:
        """6 x 6 stiffness on (N, M, L, 2 ML, 2 LN, 2 MN) engineering strains."""
        C = np.zeros((6, 6))
        C[:3, :3] = self.normal
        C[3, 3], C[4, 4], C[5, 5] = self.G_23, self.G_12, self.G_12
        return C


def transversely_isotropic(c: TransverselyIsotropic) -> LocalStiffness:
    """Stiffness from engineering constants by inverting the compliance matrix."""
    S = np.array(
        [
            [1 / c.E_N, -c.nu_12 / c.E_N, -c.nu_12 / c.E_N],
            [-c.nu_12 / c.E_N, 1 / c.E_T, -c.nu_23 / c.E_T],
            [-c.nu_12 / c.E_N, -c.nu_23 / c.E_T, 1 / c.E_T],
        ]
    )
    return LocalStiffness(normal=np.linalg.inv(S), G_12=c.G_12, G_23=c.G_23)
