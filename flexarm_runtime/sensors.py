"""What a real arm measures: joint encoders and bending-strain gauges at the link roots.

The measured vector is ``y = (theta1, theta2, kappa1, kappa2)``: the joint angles
(rad) and the root curvatures ``kappa_i = w_i''(0) = sum_j phi_ij''(0) q_ij`` (1/m).
A strain gauge at the root reads ``kappa_i`` times the distance from the neutral
axis; the link cross-section is not part of the model, so the gauges are stated
(and their noise quoted) in curvature units.  ``y = C x`` is exact (linear) in the
state ``x = (z, zd)`` for the assumed-modes model.

Noise is white at the sample instants (standard deviation per channel) and
quantisation rounds each channel to a multiple of its step.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.integrate import quad


__all__ = ["Sensors", "output_matrix", "root_curvature_coefficients", "N_OUTPUTS"]

#: y = (theta1, theta2, kappa1, kappa2).
N_OUTPUTS = 4


@dataclass(frozen=True)
class Sensors:
    """Sensor noise and resolution (0 = ideal).

    Parameters
    ----------
    noise_theta : float
        Encoder noise standard deviation, rad.
    noise_strain : float
        Strain-gauge noise standard deviation, in root curvature 1/m.
    quant_theta : float
        Encoder resolution, rad per count (0: none).
    quant_strain : float
        Strain-gauge resolution, 1/m per count (0: none).
    seed : int
        Seed of the noise generator (runs are reproducible).
    """

    noise_theta: float = 0.0
    noise_strain: float = 0.0
    quant_theta: float = 0.0
    quant_strain: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ("noise_theta", "noise_strain", "quant_theta", "quant_strain"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")

    @property
    def sigma(self) -> np.ndarray:
        """Noise standard deviations per channel, (4,)."""
        return np.array([self.noise_theta] * 2 + [self.noise_strain] * 2)

    @property
    def steps(self) -> np.ndarray:
        """Quantisation steps per channel, (4,)."""
        return np.array([self.quant_theta] * 2 + [self.quant_strain] * 2)

    @property
    def ideal(self) -> bool:
        return not (np.any(self.sigma > 0) or np.any(self.steps > 0))

    def effective_variance(self, floor=(1e-4, 1e-4)) -> np.ndarray:
        """Per-channel variance for a Kalman design: noise^2 + step^2/12, at least ``floor^2``.

        ``floor`` (rad, 1/m) keeps the filter well posed when the sensors are ideal.
        """
        fl = np.array([floor[0]] * 2 + [floor[1]] * 2)
        return np.maximum(self.sigma**2 + self.steps**2 / 12.0, fl**2)


@lru_cache(maxsize=None)
def root_curvature_coefficients(n: int, mass_ratio: float = 0.0,
                                inertia_ratio: float = 0.0) -> tuple[float, ...]:
    """Phi_j''(0) of the dimensionless modes (normalised int_0^1 Phi^2 = 1) of one link.

    ``mass_ratio``, ``inertia_ratio``: the tip body of the loaded basis (0, 0: clamped-free).
    Both bases share the form Phi = cosh - cos - sigma (sinh - sin) with the derivation's
    roots b and sigma, so Phi''(0) = 2 b^2 / norm; the norm is integrated here by scipy,
    independently of the derivation's quadrature.  ``w''(0) = sum_j Phi_j''(0) q_j / L^2``.
    """
    from derive.modes import modal_constants
    mc = modal_constants(n) if mass_ratio == 0 and inertia_ratio == 0 else \
        modal_constants(n, mass_ratio, inertia_ratio)
    out = []
    for b, sigma in zip(mc.roots, mc.sigma):
        b, sigma = float(b), float(sigma)
        phi = lambda x: np.cosh(b * x) - np.cos(b * x) - sigma * (np.sinh(b * x) - np.sin(b * x))  # noqa: E731
        norm = np.sqrt(quad(lambda x: phi(x) ** 2, 0, 1, limit=200, epsabs=0, epsrel=1e-13)[0])
        out.append(2 * b**2 / norm)        # Phi''(0) = b^2 (1 + 1) before normalisation
    return tuple(out)


def output_matrix(model, p) -> np.ndarray:
    """C (4, 2k) with y = C (z, zd) for the model's basis and the arm ``p`` (lengths)."""
    basis = model.manifest.get("basis", {"name": "clamped-free"})
    name = basis.get("name") if isinstance(basis, dict) else basis
    n, k = model.n, model.k
    if name == "clamped-free":
        ratios = [(0.0, 0.0), (0.0, 0.0)]
    elif name == "loaded":
        ratios = [(float(li["mass_ratio"]), float(li["inertia_ratio"])) for li in basis["links"]]
    else:
        raise ValueError(f"strain gauges know the clamped-free and loaded bases, the model "
                         f"uses {name!r}")
    C = np.zeros((N_OUTPUTS, 2 * k))
    C[0, 0] = C[1, 1] = 1.0
    C[2, 2:2 + n] = np.asarray(root_curvature_coefficients(n, *ratios[0])) / p.L1**2
    C[3, 2 + n:2 + 2 * n] = np.asarray(root_curvature_coefficients(n, *ratios[1])) / p.L2**2
    return C


def measure(C: np.ndarray, x: ca.SX, noise: ca.SX, sigma: ca.SX, steps: ca.SX) -> ca.SX:
    """SX of the measured y: ``C x + sigma * noise`` rounded to ``steps`` (where > 0)."""
    y = ca.DM(C) @ x + sigma * noise
    safe = ca.if_else(steps > 0, steps, 1.0)
    return ca.if_else(steps > 0, ca.floor(y / safe + 0.5) * safe, y)
