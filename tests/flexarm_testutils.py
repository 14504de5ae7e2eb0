"""Helpers shared by the flexarm tests (independent re-implementations, random draws, FD).

Nothing here imports the library's internals beyond the public API, so the
reference formulas below stay independent of ``derive/`` and ``flexarm_runtime/``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from flexarm_runtime import ArmParams

#: Parameter order of every generated function (PARAMETERS.md / MODEL.md).
PARAM_ORDER = ("L1", "L2", "rho1", "rho2", "EI1", "EI2", "m_h", "J_h", "J1", "m_p", "J_p", "g")

THETA_STAR = np.radians([90.0, 60.0])
GAINS = (np.full(2, 2000.0), np.full(2, 400.0), np.full(2, 30.0))  # G0, G1, G2 (MODEL.md)


def random_params(rng: np.random.Generator, spread: float = 0.2) -> ArmParams:
    """Nominal arm with every parameter scaled by a factor in [1 - spread, 1 + spread].

    J1 is 0 in the nominal set, so it gets a random value in [0, 0.2] kg m^2 instead,
    to exercise the hub-inertia term too.
    """
    nominal = ArmParams.nominal().as_dict()
    values = {name: v * rng.uniform(1 - spread, 1 + spread) for name, v in nominal.items()}
    values["J1"] = rng.uniform(0.0, 0.2)
    return ArmParams(**values)


def random_state(rng: np.random.Generator, n: int, q_scale: float = 0.02,
                 rate_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A random (z, zd): joint angles anywhere, modal coordinates of a few cm."""
    z = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.normal(0.0, q_scale, 2 * n)])
    zd = np.concatenate([rng.uniform(-2, 2, 2) * rate_scale,
                         rng.normal(0.0, 0.3, 2 * n) * rate_scale])
    return z, zd


def central_jacobian(f, x: np.ndarray, step) -> np.ndarray:
    """Central finite-difference Jacobian of f: R^m -> R^r (or matrices, flattened) at x."""
    x = np.asarray(x, dtype=float)
    steps = np.broadcast_to(np.asarray(step, dtype=float), x.shape)
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = steps[j]
        cols.append((np.ravel(f(x + e)) - np.ravel(f(x - e))) / (2 * steps[j]))
    return np.stack(cols, axis=-1)


def max_rel_err(actual, expected) -> float:
    """max |actual - expected| / max |expected| (norm-relative; robust to zero entries)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    scale = np.max(np.abs(expected))
    return float(np.max(np.abs(actual - expected)) / (scale if scale > 0 else 1.0))


def casadi_numeric(fun: ca.Function, *args) -> list[np.ndarray]:
    """Evaluate a CasADi Function numerically; every output as a 2-D ndarray."""
    return [np.array(o, dtype=float) for o in fun.call([ca.DM(np.asarray(a, dtype=float))
                                                        for a in args])]


def rigid_two_link(theta, theta_d, p: ArmParams):
    """Textbook rigid two-link arm in a vertical plane (X down, gravity +X, theta2 relative).

    Uniform rods (rho_i L_i), point masses m_h at joint 2 and m_p at the tip, rotary
    inertias J1 and J_h turning with theta1 and J_p with theta1 + theta2.
    Returns (D (2,2), h (2,), dV/dtheta (2,)) with h the Coriolis/centrifugal vector.
    """
    t1, t2 = theta
    w1, w2 = theta_d
    L1, L2, g = p.L1, p.L2, p.g
    m1, m2 = p.rho1 * L1, p.rho2 * L2
    # link 1 about joint 1: m1 L1^2 / 3; link 2 about its own end: m2 L2^2 / 3
    D22 = m2 * L2**2 / 3 + p.m_p * L2**2 + p.J_p
    coupling = (m2 * L2 / 2 + p.m_p * L2) * L1          # coefficient of cos(theta2)
    D11 = (p.J1 + p.J_h + m1 * L1**2 / 3 + (m2 + p.m_h + p.m_p) * L1**2
           + D22 + 2 * coupling * np.cos(t2))
    D12 = D22 + coupling * np.cos(t2)
    D = np.array([[D11, D12], [D12, D22]])
    s2 = np.sin(t2)
    h = np.array([-coupling * s2 * (2 * w1 * w2 + w2**2), coupling * s2 * w1**2])
    # V = -g sum m X, X = L cos(angle) measured from +X (down)
    a1 = g * (m1 * L1 / 2 + (m2 + p.m_h + p.m_p) * L1)
    a2 = g * (m2 * L2 / 2 + p.m_p * L2)
    dV = np.array([a1 * np.sin(t1) + a2 * np.sin(t1 + t2), a2 * np.sin(t1 + t2)])
    return D, h, dV


def cantilever_frequencies(roots, EI: float, rho: float, L: float) -> np.ndarray:
    """Bare clamped-free beam: omega_j = b_j^2 sqrt(EI / rho) / L^2, rad/s."""
    b = np.asarray([float(r) for r in roots])
    return b**2 * np.sqrt(EI / rho) / L**2
