"""Closed-form limits: the rigid two-link arm at q = 0, and the bare cantilever.

The references (tests/flexarm_testutils.py) are written out independently of derive/.
"""
from __future__ import annotations

import mpmath
import numpy as np
import pytest

from derive.modes import clamped_free_roots
from flexarm_runtime import ArmParams
from flexarm_testutils import cantilever_frequencies, max_rel_err, random_params, rigid_two_link


def test_rigid_limit_nominal_by_hand(model2, nominal):
    """One point worked by hand: theta = (90 deg, 0), both rates 1 rad/s, nominal arm.

    m1 = rho1 L1 = 2.16 kg, m2 = rho2 L2 = 0.96 kg;
    D22 = m2 L2^2 / 3 + m_p L2^2 + J_p = 0.2048 + 2.56 + 1 = 3.7648;
    c = (m2 L2 / 2 + m_p L2) L1 = 3.584 * 1.6 = 5.7344, D12 = D22 + c = 9.4992;
    D11 = J_h + m1 L1^2 / 3 + (m2 + m_h + m_p) L1^2 + D22 + 2 c
        = 0.46 + 1.8432 + 24.4736 + 3.7648 + 11.4688 = 42.0104;
    dV/dtheta = g (m1 L1 / 2 + (m2 + m_h + m_p) L1 + 3.584, 3.584) = 9.81 (20.608, 3.584)."""
    z = np.zeros(6)
    z[0] = np.pi / 2
    zd = np.zeros(6)
    zd[:2] = 1.0
    D = model2.mass_matrix(z, nominal)
    np.testing.assert_allclose(D[1, 1], 3.7648, rtol=1e-12)
    np.testing.assert_allclose(D[0, 1], 9.4992, rtol=1e-12)
    np.testing.assert_allclose(D[0, 0], 42.0104, rtol=1e-12)
    np.testing.assert_allclose(model2.grad_V(z, nominal)[:2], [9.81 * 20.608, 9.81 * 3.584], rtol=1e-12)
    np.testing.assert_allclose(model2.h(z, zd, nominal)[:2], [0.0, 0.0], atol=1e-12)  # sin(theta2) = 0


@pytest.mark.parametrize("seed", range(5))
def test_rigid_limit_theta_blocks(model2, seed):
    """At q = 0, qd = 0: D_theta-theta, h_theta and dV/dtheta equal the textbook rigid
    two-link arm in a vertical plane (random angles, rates and parameters; 1e-12)."""
    rng = np.random.default_rng(seed)
    p = random_params(rng, spread=0.5)
    theta, theta_d = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
    z, zd = np.zeros(6), np.zeros(6)
    z[:2], zd[:2] = theta, theta_d
    D_ref, h_ref, dV_ref = rigid_two_link(theta, theta_d, p)
    assert max_rel_err(model2.mass_matrix(z, p)[:2, :2], D_ref) < 1e-12
    assert max_rel_err(model2.h(z, zd, p)[:2], h_ref) < 1e-12
    assert max_rel_err(model2.grad_V(z, p)[:2], dV_ref) < 1e-12
    np.testing.assert_array_equal(model2.tip_deflection(z, p), [0.0, 0.0])


def test_rigid_limit_energy(model2):
    """At q = 0: K = 1/2 thd^T D_rigid thd and V = -g sum m X (X down) exactly (1e-12)."""
    rng = np.random.default_rng(77)
    p = random_params(rng)
    theta, theta_d = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
    z, zd = np.zeros(6), np.zeros(6)
    z[:2], zd[:2] = theta, theta_d
    D_ref, _, _ = rigid_two_link(theta, theta_d, p)
    t1, t12 = theta[0], theta.sum()
    m1, m2 = p.rho1 * p.L1, p.rho2 * p.L2
    V_ref = -p.g * (m1 * p.L1 / 2 * np.cos(t1) + (m2 + p.m_h + p.m_p) * p.L1 * np.cos(t1)
                    + (m2 / 2 + p.m_p) * p.L2 * np.cos(t12))
    K, V = model2.energy(z, zd, p)
    assert K == pytest.approx(0.5 * theta_d @ D_ref @ theta_d, rel=1e-12)
    assert V == pytest.approx(V_ref, rel=1e-12)


def _bare_links(EI2=530.0, rho2=1e-9):
    """Motor, payload and link 2 (nearly) massless, no gravity.  Link 2's stiffness is scaled
    with its mass (EI2 / rho2 = nominal 530 / 1.2 unless given) so its own frequencies stay
    in the same range as link 1's and the eigenproblem stays well conditioned."""
    return ArmParams.nominal().replace(m_h=0.0, m_p=0.0, J_h=0.0, J_p=0.0, J1=0.0, g=0.0,
                                       rho2=rho2, EI2=EI2)


def _mp_locked_frequencies(D, H):
    """sqrt(eig(D22^-1 K_q)) in 40-digit mpmath, from the model's float matrices."""
    with mpmath.workdps(40):
        lam = mpmath.eig(mpmath.matrix(D.tolist()) ** -1 * mpmath.matrix(H.tolist()),
                         left=False, right=False)
        return np.sort([float(mpmath.sqrt(mpmath.re(x))) for x in lam])


def test_cantilever_limit_link1(model2):
    """m_h = m_p = J_h = J_p = 0, rho2 = 1e-9, EI2 = 530 N m^2, g = 0: the lowest two locked-joint
    frequencies are link 1's bare cantilever b_j^2 sqrt(EI1 / rho1) / L1^2, at any joint angles;
    link 2's own are far above.

    Tolerances: the eigenvalues of the model's D22, K_q computed in 40-digit arithmetic must
    match to 1e-8 (link 2's residual mass shifts them by ~3e-9); Model.locked_frequencies
    (double-precision scipy eigh) to 1e-6, because cond(D22) ~ 3e9 in this limit costs it
    about 2e-7."""
    p = _bare_links()
    roots = clamped_free_roots(2)
    expected = cantilever_frequencies(roots, p.EI1, p.rho1, p.L1)
    rng = np.random.default_rng(3)
    for _ in range(3):
        z = np.concatenate([rng.uniform(-np.pi, np.pi, 2), np.zeros(4)])
        D, H = model2.mass_matrix(z, p)[2:, 2:], model2.hess_V(z, p)[2:, 2:]
        np.testing.assert_allclose(_mp_locked_frequencies(D, H)[:2], expected, rtol=1e-8)
        w = model2.locked_frequencies(z, p)
        np.testing.assert_allclose(w[:2], expected, rtol=1e-6)
        assert w[2] > 100 * expected[-1]


def test_cantilever_limit_both_links(model2):
    """Same limit with EI2 = 530 * 1e-9 / 1.2 so link 2 keeps its nominal EI/rho: the four
    locked-joint frequencies are the union of both links' bare cantilever frequencies (link 2
    is light, so it sees link 1's tip as a clamp), 1e-7 relative, at random angles."""
    rho2 = 1e-9
    p = _bare_links(EI2=530.0 / 1.2 * rho2, rho2=rho2)
    roots = clamped_free_roots(2)
    expected = np.sort(np.concatenate([cantilever_frequencies(roots, p.EI1, p.rho1, p.L1),
                                       cantilever_frequencies(roots, p.EI2, p.rho2, p.L2)]))
    rng = np.random.default_rng(4)
    for _ in range(3):
        z = np.concatenate([rng.uniform(-np.pi, np.pi, 2), np.zeros(4)])
        np.testing.assert_allclose(model2.locked_frequencies(z, p), expected, rtol=1e-7)
        # without gravity the stiffness is pure strain: EI_i / L_i^3 diag(b^4)
        b4 = np.array([float(b) ** 4 for b in roots])
        K_ref = np.diag(np.concatenate([p.EI1 / p.L1**3 * b4, p.EI2 / p.L2**3 * b4]))
        assert max_rel_err(model2.hess_V(z, p)[2:, 2:], K_ref) < 1e-12
