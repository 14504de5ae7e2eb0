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

import casadi as ca
import numpy as np

from .shapes import manifest_ratios, mode_shapes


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


def root_curvature_coefficients(n: int, mass_ratio: float = 0.0,
                                inertia_ratio: float = 0.0) -> np.ndarray:
    """Phi_j''(0) of one link's dimensionless modes (normalised int_0^1 Phi^2 = 1), (n,).

    ``mass_ratio``, ``inertia_ratio``: the tip body of the loaded basis (0, 0: clamped-free).
    ``w''(0) = sum_j Phi_j''(0) q_j / L^2``.
    """
    return mode_shapes(n, mass_ratio, inertia_ratio).ddphi(0.0)[0]


def output_matrix(model, p) -> np.ndarray:
    """C (4, 2k) with y = C (z, zd) for the model's basis and the arm ``p`` (lengths)."""
    ratios = manifest_ratios(model.manifest)
    n, k = model.n, model.k
    C = np.zeros((N_OUTPUTS, 2 * k))
    C[0, 0] = C[1, 1] = 1.0
    C[2, 2:2 + n] = root_curvature_coefficients(n, *ratios[0]) / p.L1**2
    C[3, 2 + n:2 + 2 * n] = root_curvature_coefficients(n, *ratios[1]) / p.L2**2
    return C


def measure(C: np.ndarray, x: ca.SX, noise: ca.SX, sigma: ca.SX, steps: ca.SX) -> ca.SX:
    """SX of the measured y: ``C x + sigma * noise`` rounded to ``steps`` (where > 0)."""
    y = ca.DM(C) @ x + sigma * noise
    safe = ca.if_else(steps > 0, steps, 1.0)
    return ca.if_else(steps > 0, ca.floor(y / safe + 0.5) * safe, y)
