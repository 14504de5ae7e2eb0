"""Mode shapes of either basis as NumPy functions, for the parts that need w(x) itself.

The derivation keeps only modal integrals; the animation (the deformed arm) and the
strain gauges (root curvature) rebuild phi_j from the derivation's roots b_j and
sigma_j.  Both bases share the form Phi = cosh - cos - sigma (sinh - sin); the
normalisation int_0^1 Phi^2 dxi = 1 (MODEL.md) is integrated here by Gauss-Legendre
quadrature, not taken from the derivation.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["ModeShapes", "mode_shapes", "CLAMPED_FREE", "manifest_ratios", "basis_ratios"]


class ModeShapes:
    """phi_j(xi), phi_j'(xi) (d/dxi) of the first n modes of one link, xi = x / L in [0, 1].

    Clamped-free, or (``mass_ratio``, ``inertia_ratio`` > 0) the loaded basis's tip-body modes.
    """

    def __init__(self, n: int, mass_ratio: float = 0.0, inertia_ratio: float = 0.0):
        from derive.modes import modal_constants
        mc = (modal_constants(n) if mass_ratio == 0 and inertia_ratio == 0
              else modal_constants(n, mass_ratio, inertia_ratio))
        self.n = n
        self.b = np.array([float(b) for b in mc.roots])
        self.sigma = np.array([float(s) for s in mc.sigma])
        xg, wg = np.polynomial.legendre.leggauss(200)
        xi = 0.5 * (xg + 1.0)
        raw = self._raw(xi)
        self.scale = 1.0 / np.sqrt(0.5 * (wg @ raw**2))  # int_0^1 Phi^2 dxi = 1

    def _raw(self, xi) -> np.ndarray:
        bx = np.outer(np.atleast_1d(xi), self.b)
        return (np.cosh(bx) - np.cos(bx)
                - self.sigma * (np.sinh(bx) - np.sin(bx)))

    def phi(self, xi) -> np.ndarray:
        """(len(xi), n) mode values."""
        return self._raw(xi) * self.scale

    def dphi(self, xi) -> np.ndarray:
        """(len(xi), n) derivatives with respect to xi."""
        bx = np.outer(np.atleast_1d(xi), self.b)
        return self.scale * self.b * (np.sinh(bx) + np.sin(bx)
                                      - self.sigma * (np.cosh(bx) - np.cos(bx)))

    def ddphi(self, xi) -> np.ndarray:
        """(len(xi), n) second derivatives with respect to xi."""
        bx = np.outer(np.atleast_1d(xi), self.b)
        return self.scale * self.b**2 * (np.cosh(bx) + np.cos(bx)
                                         - self.sigma * (np.sinh(bx) + np.sin(bx)))


@lru_cache(maxsize=None)
def mode_shapes(n: int, mass_ratio: float = 0.0, inertia_ratio: float = 0.0) -> ModeShapes:
    return ModeShapes(n, mass_ratio, inertia_ratio)


#: Tip-body ratios (mass, inertia) per link: the clamped-free basis.
CLAMPED_FREE = ((0.0, 0.0), (0.0, 0.0))


def manifest_ratios(manifest: dict) -> tuple:
    """Per-link (mass_ratio, inertia_ratio) of a model's basis, from its manifest."""
    basis = manifest.get("basis", {"name": "clamped-free"})
    name = basis.get("name") if isinstance(basis, dict) else basis
    if name == "clamped-free":
        return CLAMPED_FREE
    if name != "loaded":
        raise ValueError(f"mode shapes are known for the clamped-free and loaded bases, "
                         f"the model uses {name!r}")
    return tuple((float(li["mass_ratio"]), float(li["inertia_ratio"])) for li in basis["links"])


def basis_ratios(n: int, basis: str = "clamped-free") -> tuple:
    """Per-link (mass_ratio, inertia_ratio) of a basis, from its model's manifest."""
    if basis == "clamped-free":
        return CLAMPED_FREE
    from .model import load_model
    return manifest_ratios(load_model(n, basis=basis).manifest)
