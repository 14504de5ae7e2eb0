"""Command generators: the third-order generator (3.11) and chapter 5's reference model (5.2).

Both are linear, decoupled per joint, and start at rest at theta = 0.  Their
states and derivatives are written as CasADi SX expressions so they integrate
inside the compiled closed loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["characteristic", "CommandGenerator", "ReferenceModel", "tracking_gains"]


def characteristic(poles) -> np.ndarray:
    """Real monic polynomial coefficients [1, a2, a1, a0] with the given roots (3 poles)."""
    poles = [complex(p) for p in poles]
    if len(poles) != 3:
        raise ValueError(f"a third-order generator needs 3 poles, got {len(poles)}")
    coeffs = np.poly(poles)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * np.max(np.abs(coeffs)):
        raise ValueError(f"poles {poles} are not closed under conjugation")
    if any(p.real >= 0 for p in poles):
        raise ValueError(f"command poles must be stable (Re < 0), got {poles}")
    return coeffs.real


def tracking_gains(poles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G0, G1, G2) diagonals giving the tracking error (3.10) the poles, e.g. -10, -10+-10j -> (2000, 400, 30)."""
    _, g2, g1, g0 = characteristic(poles)
    return np.full(2, g0), np.full(2, g1), np.full(2, g2)


@dataclass(frozen=True)
class CommandGenerator:
    """theta_c''' + a2 theta_c'' + a1 theta_c' + a0 theta_c = a0 theta*  (3.11), per joint.

    State (6,): (theta_c, theta_c', theta_c'') for both joints, rad.
    """

    poles: tuple = (-2.0, -2 + 2j, -2 - 2j)
    size = 6

    def derivative(self, c: ca.SX, theta_star: ca.SX) -> ca.SX:
        _, a2, a1, a0 = characteristic(self.poles)
        th, thd, thdd = c[0:2], c[2:4], c[4:6]
        return ca.vertcat(thd, thdd, -a2 * thdd - a1 * thd - a0 * (th - theta_star))

    def outputs(self, c: ca.SX, theta_star: ca.SX):
        """(theta_c, theta_c', theta_c'')."""
        return c[0:2], c[2:4], c[4:6]


@dataclass(frozen=True)
class ReferenceModel:
    """theta_c'' = -C theta_c' - K (theta_c - r)  (5.2), r = theta* filtered by 2/(s + 2).

    MODEL.md: with zeta = 0.707 and omega_n = 2/zeta this gives chapter 3's command.
    State (6,): (r, theta_c, theta_c') for both joints, rad.
    """

    zeta: float = 0.707
    omega_n: float = 2.0 / 0.707
    filter_pole: float = 2.0
    size = 6

    def derivative(self, c: ca.SX, theta_star: ca.SX) -> ca.SX:
        r, th, thd = c[0:2], c[2:4], c[4:6]
        thdd = -2 * self.zeta * self.omega_n * thd - self.omega_n**2 * (th - r)
        return ca.vertcat(self.filter_pole * (theta_star - r), thd, thdd)

    def outputs(self, c: ca.SX, theta_star: ca.SX):
        r, th, thd = c[0:2], c[2:4], c[4:6]
        thdd = -2 * self.zeta * self.omega_n * thd - self.omega_n**2 * (th - r)
        return th, thd, thdd
