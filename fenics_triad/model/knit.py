"""Knit geometry -> microplane triads (n, m, l), weights w_mu and the geometric subset.

A triad sits at each of K points along one stitch's yarn centreline: n is the unit
tangent (the yarn direction), m and l complete a right-handed orthonormal frame, and
the weight w_mu is the yarn length the triad stands for, normalised so sum w_mu = 1
(eq. 12). Any knit is a centreline callable, or an explicit list of directions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["Triads", "from_centreline", "from_directions", "plain_jersey"]


@dataclasses.dataclass(frozen=True)
class Triads:
    """K microplane triads: rows of ``n``, ``m``, ``l`` (K x 3) and their weights."""

    n: np.ndarray
    m: np.ndarray
    l: np.ndarray
    weights: np.ndarray
    geometric: np.ndarray

    def __post_init__(self):
        K = len(self.weights)
        for name in ("n", "m", "l"):
            a = getattr(self, name)
            if a.shape != (K, 3):
                raise ValueError(f"triads.{name}: expected shape ({K}, 3), got {a.shape}")
        if self.geometric.shape != (K,):
            raise ValueError(f"triads.geometric: expected shape ({K},)")
        if np.any(self.weights < 0) or abs(self.weights.sum() - 1.0) > 1e-12:
            raise ValueError("triads.weights: must be >= 0 and sum to 1 (eq. 12)")
        frames = np.stack([self.n, self.m, self.l], axis=1)
        if not np.allclose(frames @ frames.transpose(0, 2, 1), np.eye(3), atol=1e-10):
            raise ValueError("triads: n, m, l must be orthonormal")

    def __len__(self) -> int:
        return len(self.weights)

    @property
    def frames(self) -> np.ndarray:
        """Rotation matrices R_mu with rows n, m, l (K x 3 x 3): local = R eps R^T."""
        return np.stack([self.n, self.m, self.l], axis=1)

    def rotated(self, R: np.ndarray) -> Triads:
        """Return the triads rotated by the proper orthogonal matrix R."""
        return dataclasses.replace(self, n=self.n @ R.T, m=self.m @ R.T, l=self.l @ R.T)

    def merged(self, count: int) -> Triads:
        """Merge neighbours into ``count`` triads: weight-averaged n, weights summed."""
        K = len(self)
        if count <= 0 or K % count:
            raise ValueError(f"triads.merged: {count} does not divide {K}")
        g = K // count
        # align signs of n within a group before averaging (n and -n are the same yarn)
        n = self.n.reshape(count, g, 3)
        sign = np.sign(np.einsum("cgi,ci->cg", n, n[:, 0, :]))
        sign[sign == 0] = 1.0
        w = self.weights.reshape(count, g)
        navg = np.einsum("cg,cgi->ci", w * sign, n)
        geo = self.geometric.reshape(count, g)
        return from_directions(navg, w.sum(axis=1), np.array([np.average(x, weights=ww) >= 0.5
                                                              for x, ww in zip(geo, w)]))


def _complete(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return m, l completing n to right-handed frames, l closest to the z axis."""
    ref = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    l = ref - np.sum(ref * n, axis=1, keepdims=True) * n
    l /= np.linalg.norm(l, axis=1, keepdims=True)
    m = np.cross(l, n)
    return m, l


def from_directions(
    n: Sequence | np.ndarray,
    weights: Sequence | np.ndarray,
    geometric: Sequence | np.ndarray | None = None,
) -> Triads:
    """Triads from explicit yarn directions (normalised here) and weights (normalised here).

    Since C^yar and C^geo are transversely isotropic about n, any orthonormal
    completion m, l gives the same stress; l is taken closest to the z axis.
    """
    n = np.asarray(n, dtype=float).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    geo = np.zeros(len(w), bool) if geometric is None else np.asarray(geometric, dtype=bool)
    m, l = _complete(n)
    return Triads(n=n, m=m, l=l, weights=w, geometric=geo)


def from_centreline(
    gamma: Callable[[np.ndarray], np.ndarray],
    count: int = 16,
    period: float = 2 * np.pi,
    scale: Sequence[float] = (1.0, 1.0, 1.0),
    geometric: Sequence[bool] | np.ndarray | None = None,
    dgamma: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Triads:
    """Triads at t_k = period (k - 1) / count along a stitch centreline gamma(t) -> (3, ...).

    Args:
        gamma: the centreline, one stitch for t in [0, period).
        count: number of triads K.
        period: parameter length of one stitch.
        scale: factors applied to x, y, z (stitch width and height).
        geometric: mask of the triads with a geometric stage (default: none).
        dgamma: gamma'(t); central differences of gamma when omitted.

    Returns:
        Triads with n = gamma' / norm(gamma') and weights proportional to the yarn length
        of [t_k - dt/2, t_k + dt/2].
    """
    s = np.asarray(scale, dtype=float).reshape(3, 1)
    if dgamma is None:
        def dgamma(t, _h=1e-6 * period):
            return (np.asarray(gamma(t + _h)) - np.asarray(gamma(t - _h))) / (2 * _h)
    dt = period / count
    tk = dt * np.arange(count)
    n = (s * np.asarray(dgamma(tk), dtype=float)).T
    # yarn length of each triad's segment by 8-point Gauss-Legendre quadrature
    xg, wg = np.polynomial.legendre.leggauss(8)
    ts = tk[:, None] + 0.5 * dt * xg[None, :]
    speed = np.linalg.norm(s[:, :, None] * np.asarray(dgamma(ts), dtype=float), axis=0)
    length = 0.5 * dt * speed @ wg
    return from_directions(n, length, geometric)


def plain_jersey(
    width: float | None = 4.0e-3,
    height: float | None = None,
    a: float = 1.5,
    h: float = 4.0,
    d: float = 1.0,
    count: int = 16,
) -> Triads:
    """The paper's 16 triads along one plain-jersey stitch (Fig. 2C).

    Centreline gamma(t) = (t + a sin 2t, h cos t, d cos 2t), t in [0, 2 pi) (K. Crane's
    plain-knit-yarn curve); x is scaled to the wale spacing ``width``
    (m), y and z to the course spacing ``height`` (m; default keeps the curve's aspect,
    course spacing h + 1/2). Triads 1, 5, 9, 13 (t = 0, pi/2, pi, 3 pi/2) have no
    geometric stage, the others (2-4, 6-8, 10-12, 14-16) do.
    """
    sx = 1.0 if width is None else width / (2 * np.pi)
    sy = sx if height is None else height / (h + 0.5)

    def gamma(t):
        return np.array([t + a * np.sin(2 * t), h * np.cos(t), d * np.cos(2 * t)])

    def dgamma(t):
        return np.array([1 + 2 * a * np.cos(2 * t), -h * np.sin(t), -2 * d * np.sin(2 * t)])

    geometric = np.ones(count, bool)
    if count == 16:
        geometric[[0, 4, 8, 12]] = False
    return from_centreline(gamma, count, 2 * np.pi, (sx, sy, sy), geometric, dgamma)
