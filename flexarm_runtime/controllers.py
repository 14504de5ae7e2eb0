"""The thesis's control laws as CasADi SX expressions, built from small shared pieces.

Each law is a function of SX symbols so that plant, controller and command
generator integrate as one CasADi system (no Python in the right-hand side).

* :func:`inverse_law`   -- (3.7) with servo-compensator (3.8); ``simplified=True`` is
  (4.8), the same law with the Coriolis/centrifugal terms left out of c2;
* :func:`inverse_stabiliser_term` -- v = -F x_tilde of (3.24), entering as D2^-1 v (3.20);
* :func:`adaptive_law`  -- (5.11)-(5.13) with the simplified Pi of (5.17);
* :func:`plant_stabiliser_law` -- u_s = u* - F dx of (5.23).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import solve_continuous_lyapunov

__all__ = ["inverse_law", "inverse_stabiliser_term", "AdaptiveDesign", "adaptive_law",
           "plant_stabiliser_law", "solve2"]


def solve2(M: ca.SX, b: ca.SX) -> ca.SX:
    """M^-1 b for a 2x2 SX matrix (Cramer's rule)."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return ca.vertcat(M[1, 1] * b[0] - M[0, 1] * b[1], M[0, 0] * b[1] - M[1, 0] * b[0]) / det


def inverse_law(inversion_terms: ca.Function, z, zd, p_inv, theta_c, theta_c_d, theta_c_dd, w,
                G0, G1, G2, v=0, simplified: bool = False) -> ca.SX:
    """u = D2^-1 (-c2 - G2 e' - G1 e - G0 w + theta_c'' + v), e = theta - theta_c.

    ``p_inv`` is the parameter vector of the model the inversion uses (MODEL.md:
    the plant's by default).  ``v`` is the stabiliser's signal (3.20)-(3.21).
    """
    c2, D2, c2_simplified = inversion_terms(z, zd, p_inv)
    e, e_d = z[0:2] - theta_c, zd[0:2] - theta_c_d
    c = c2_simplified if simplified else c2
    return solve2(D2, -c - G2 * e_d - G1 * e - G0 * w + theta_c_dd + v)


def inverse_stabiliser_term(F: ca.SX, z, zd, q_star, theta_c, theta_c_d, w) -> ca.SX:
    """v = -F x_tilde, x_tilde = (theta - theta_c, q - q*, theta' - theta_c', q', w) (MODEL.md)."""
    x_tilde = ca.vertcat(z[0:2] - theta_c, z[2:] - q_star, zd[0:2] - theta_c_d, zd[2:], w)
    return -F @ x_tilde


def plant_stabiliser_law(F: ca.SX, u_star, z, zd, q_star, theta_c, theta_c_d, zs) -> ca.SX:
    """u_s = u* - F dx, dx = (theta - theta_c, q - q*, theta' - theta_c', q', zs)  (5.23)."""
    dx = ca.vertcat(z[0:2] - theta_c, z[2:] - q_star, zd[0:2] - theta_c_d, zd[2:], zs)
    return u_star - F @ dx


@dataclass(frozen=True)
class AdaptiveDesign:
    """Constants of the adaptive law (thesis 5.5): Q = I, beta(0) = 200, eps(0) = 0.1, N = 100 I, n8 = 0.2.

    ``P`` solves P A + A^T P = -Q (5.10) for the error dynamics A of (5.4).
    """

    zeta: float = 0.707
    omega_n: float = 2.0 / 0.707
    beta0: tuple = (200.0, 200.0, 200.0, 200.0)
    eps0: float = 0.1
    N: tuple = (100.0, 100.0, 100.0, 100.0)
    n8: float = 0.2

    @property
    def A(self) -> np.ndarray:
        K, C = self.omega_n**2, 2 * self.zeta * self.omega_n
        return np.block([[np.zeros((2, 2)), np.eye(2)], [-K * np.eye(2), -C * np.eye(2)]])

    @property
    def P(self) -> np.ndarray:
        return solve_continuous_lyapunov(self.A.T, -np.eye(4))

    @property
    def BtP(self) -> np.ndarray:
        """B^T P, (2, 4), with B = [0; I]."""
        return self.P[2:, :]


def _norm(x):
    return ca.sqrt(ca.sumsqr(x))


def adaptive_law(design: AdaptiveDesign, e: ca.SX, e_d: ca.SX, beta_hat: ca.SX, eps: ca.SX):
    """Torque and adaptation rate of (5.11)-(5.13), simplified Pi (5.17).

    Returns ``(u (2,), beta_hat_rate (4,))``.
    """
    ne, ned = _norm(e), _norm(e_d)
    regressor = ca.vertcat(ne, ned, ned**2, 1)
    Pi = ca.dot(beta_hat, regressor)
    alpha = 2 * ca.DM(design.BtP) @ ca.vertcat(e, e_d)          # (5.12)
    eta = Pi * alpha / eps                                        # 2 Pi B^T P e / eps
    nu = eta / ca.fmax(1, _norm(eta))                             # sat of (5.13)
    return -Pi * nu, ca.DM(np.asarray(design.N)) * regressor * _norm(alpha)
