"""K, V, D, dV/dz and the tip deflections against an independent implementation of MODEL.md.

The reference below is written from MODEL.md's geometry only: mode shapes from the formula
(roots by scipy brentq, normalised by quadrature), point positions
``R(theta1) (x, w1(x))`` and ``p_tip1 + R(a2) (x, w2(x))`` with ``a2 = theta1 + w1'(L1) + theta2``,
velocities by complex-step differentiation of the positions along zd, and the integrals
over each link by 40-point Gauss-Legendre quadrature.  Nothing is shared with derive/.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from flexarm_testutils import max_rel_err, random_params, random_state

NODES, WEIGHTS = np.polynomial.legendre.leggauss(40)
XI = (NODES + 1) / 2            # quadrature nodes on [0, 1]
W_XI = WEIGHTS / 2
CSTEP = 1e-30                    # complex-step size


def _roots(n):
    f = lambda b: np.cos(b) * np.cosh(b) + 1  # noqa: E731
    out = [brentq(f, 1.0, 3.0, xtol=1e-15)]
    for j in range(2, n + 1):
        c = (j - 0.5) * np.pi
        out.append(brentq(f, c - 0.3, c + 0.3, xtol=1e-15))
    return np.array(out)


class Shapes:
    """Phi_j(xi), Phi_j'(xi), Phi_j''(xi) for the first n clamped-free modes, int Phi^2 = 1."""

    def __init__(self, n):
        self.b = _roots(n)
        b = self.b
        self.sigma = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
        raw = self._phi(XI, 1.0)
        self.scale = 1 / np.sqrt(W_XI @ raw.T**2)

    def _phi(self, xi, scale):
        bx = np.multiply.outer(self.b, xi)
        s = self.sigma[:, None]
        return np.asarray(scale)[..., None] * (np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx)))

    def phi(self, xi):
        return self._phi(np.atleast_1d(xi), self.scale)             # (n, len(xi))

    def dphi(self, xi):
        bx = np.multiply.outer(self.b, np.atleast_1d(xi))
        s = self.sigma[:, None]
        return (self.scale * self.b)[:, None] * (np.sinh(bx) + np.sin(bx) - s * (np.cosh(bx) - np.cos(bx)))

    def ddphi(self, xi):
        bx = np.multiply.outer(self.b, np.atleast_1d(xi))
        s = self.sigma[:, None]
        return (self.scale * self.b**2)[:, None] * (np.cosh(bx) + np.cos(bx) - s * (np.sinh(bx) + np.sin(bx)))


def _rot(a, v):
    """R(a) v for v of shape (2, m); a may be complex (complex step)."""
    return np.stack([np.cos(a) * v[0] - np.sin(a) * v[1], np.sin(a) * v[0] + np.cos(a) * v[1]])


def geometry(z, p, S):
    """Positions of link points, motor, payload and the three body angles (X down)."""
    n = len(S.b)
    th1, th2, q1, q2 = z[0], z[1], z[2:2 + n], z[2 + n:]
    x1, x2 = p.L1 * XI, p.L2 * XI
    w1 = q1 @ S.phi(XI)
    w2 = q2 @ S.phi(XI)
    w1_tip, w2_tip = q1 @ S.phi(1.0)[:, 0], q2 @ S.phi(1.0)[:, 0]
    slope1 = q1 @ S.dphi(1.0)[:, 0] / p.L1
    slope2 = q2 @ S.dphi(1.0)[:, 0] / p.L2
    a1 = th1 + slope1                                      # motor angle (link 1's tip)
    a2 = a1 + th2                                          # link 2's frame
    link1 = _rot(th1, np.stack([x1, w1]))
    tip1 = _rot(th1, np.array([[p.L1], [w1_tip]]))[:, 0]
    link2 = tip1[:, None] + _rot(a2, np.stack([x2, w2]))
    tip2 = tip1 + _rot(a2, np.array([[p.L2], [w2_tip]]))[:, 0]
    return dict(link1=link1, link2=link2, tip1=tip1, tip2=tip2, angles=(th1, a1, a2 + slope2),
                w=(w1_tip, w2_tip))


def kinetic(z, zd, p, S):
    """K from velocities d/dt = d/dz . zd by complex step (exact to rounding)."""
    g = geometry(z + 1j * CSTEP * zd, p, S)
    v = {key: np.imag(np.asarray(val)) / CSTEP for key, val in g.items() if key != "angles"}
    om = [np.imag(a) / CSTEP for a in g["angles"]]
    K = (p.rho1 * p.L1 / 2 * W_XI @ np.sum(v["link1"] ** 2, axis=0)
         + p.rho2 * p.L2 / 2 * W_XI @ np.sum(v["link2"] ** 2, axis=0)
         + p.m_h / 2 * v["tip1"] @ v["tip1"] + p.m_p / 2 * v["tip2"] @ v["tip2"]
         + p.J1 / 2 * om[0] ** 2 + p.J_h / 2 * om[1] ** 2 + p.J_p / 2 * om[2] ** 2)
    return float(K)


def potential(z, p, S):
    """V = -g (int rho X + m_h X_tip1 + m_p X_tip2) + 1/2 EI int (w'')^2 (may be complex)."""
    n = len(S.b)
    g = geometry(z, p, S)
    gravity = -p.g * (p.rho1 * p.L1 * W_XI @ g["link1"][0] + p.rho2 * p.L2 * W_XI @ g["link2"][0]
                      + p.m_h * g["tip1"][0] + p.m_p * g["tip2"][0])
    strain = 0.0
    for q, L, EI in ((z[2:2 + n], p.L1, p.EI1), (z[2 + n:], p.L2, p.EI2)):
        wdd = q @ S.ddphi(XI) / L**2
        strain = strain + EI / 2 * L * (W_XI @ wdd**2)
    return gravity + strain


def mass_matrix(z, p, S, k):
    """D by polarisation of the (exactly quadratic) reference K."""
    E = np.eye(k)
    diag = np.array([2 * kinetic(z, E[i], p, S) for i in range(k)])
    D = np.diag(diag)
    for i in range(k):
        for j in range(i + 1, k):
            D[i, j] = D[j, i] = kinetic(z, E[i] + E[j], p, S) - (diag[i] + diag[j]) / 2
    return D


def grad_potential(z, p, S):
    """dV/dz by complex step of the reference V."""
    return np.array([np.imag(potential(z + 1j * CSTEP * e, p, S)) / CSTEP for e in np.eye(len(z))])


@pytest.mark.parametrize("seed", [81, 82, 83, 84])
def test_energies_match_independent_model(model2, seed):
    """Random flexible states (|q| ~ 0.05) and parameters: K, V (1e-10), D (1e-10 of max |D|),
    dV/dz (1e-9), tip deflections w_i(L_i) (1e-12)."""
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    z, zd = random_state(rng, 2, q_scale=0.05)
    S = Shapes(2)
    K, V = model2.energy(z, zd, p)
    assert K == pytest.approx(kinetic(z, zd, p, S), rel=1e-10)
    assert V == pytest.approx(float(np.real(potential(z, p, S))), rel=1e-10)
    assert max_rel_err(model2.mass_matrix(z, p), mass_matrix(z, p, S, 6)) < 1e-10
    assert max_rel_err(model2.grad_V(z, p), grad_potential(z, p, S)) < 1e-9
    w_ref = np.real(geometry(z, p, S)["w"])
    assert max_rel_err(model2.tip_deflection(z, p), w_ref) < 1e-12


def test_reference_itself_rigid_limit(model2, nominal):
    """Sanity of the reference: at q = 0 its D equals the compiled one (so the comparison
    above is not vacuous in the rigid part either) and its strain energy vanishes."""
    S = Shapes(2)
    z = np.array([0.7, -0.4, 0, 0, 0, 0])
    assert max_rel_err(mass_matrix(z, nominal, S, 6), model2.mass_matrix(z, nominal)) < 1e-10
    zq = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    nograv = nominal.replace(g=0.0)
    # a pure first-mode deflection of link 1: strain = 1/2 EI1 b1^4 / L1^3 q^2
    expected = 0.5 * nominal.EI1 * S.b[0] ** 4 / nominal.L1**3 * 0.01**2
    assert float(np.real(potential(zq, nograv, S))) == pytest.approx(expected, rel=1e-12)
    assert model2.energy(zq, np.zeros(6), nograv)[1] == pytest.approx(expected, rel=1e-12)
