"""n-genericity: models derived for n = 1, 3, 4 (into a temporary root) beside the committed n = 2.

The session fixture derives and compiles them (~8 s derive, ~8 s compile on an empty cache),
so these tests are marked slow.
"""
from __future__ import annotations

import numpy as np
import pytest

from derive.modes import clamped_free_roots
from flexarm_runtime import ArmParams
from flexarm_testutils import (THETA_STAR, cantilever_frequencies, casadi_numeric, max_rel_err,
                               random_params, random_state, rigid_two_link)

pytestmark = pytest.mark.slow

NS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def frequencies(derived_models, nominal):
    """Locked-joint frequencies at z* = (90 deg, 60 deg, q*) for each n."""
    out = {}
    for n, m in derived_models.items():
        z_star, _ = m.equilibrium(THETA_STAR, nominal)
        out[n] = m.locked_frequencies(z_star, nominal)
    return out


def test_shapes_per_n(derived_models, nominal):
    assert tuple(derived_models) == NS
    for n, m in derived_models.items():
        k = 2 + 2 * n
        assert m.n == n and m.k == k and m.manifest["n"] == n
        z = np.zeros(k)
        assert m.mass_matrix(z, nominal).shape == (k, k)
        assert m.h(z, z, nominal).shape == (k,)
        A, B = m.linearize_inverse(z, nominal, np.ones(2), np.ones(2), np.ones(2))
        assert A.shape == (2 * k + 2, 2 * k + 2) and B.shape == (2 * k + 2, 2)


def test_frequencies_converge(frequencies):
    """The lowest two (and, from n = 2 on, the next two) decrease monotonically with n and
    change less and less (Rayleigh-Ritz with nested mode sets)."""
    for j in range(2):
        f = np.array([frequencies[n][j] for n in NS])
        steps = -np.diff(f)
        assert np.all(steps > 0), (j, f)
        assert np.all(np.diff(steps) < 0), (j, f)
        assert steps[-1] < 0.02 * f[-1]      # n = 3 -> 4 moves the lowest pair by < 2 %
    for j in (2, 3):
        f = np.array([frequencies[n][j] for n in NS[1:]])
        assert np.all(np.diff(f) < 0), (j, f)
    assert [len(frequencies[n]) for n in NS] == [2 * n for n in NS]


def test_frequencies_n2_match_parameters_md(frequencies):
    np.testing.assert_allclose(frequencies[2], [13.0, 28.5, 113.6, 236.3], atol=0.05)


def test_frequencies_approach_n5_values(frequencies):
    """PARAMETERS.md quotes n = 5: 12.8, 27.6 rad/s for the lowest pair; n = 4 lies between
    n = 3 and that (each to 0.05 rad/s)."""
    for j, f5 in enumerate((12.8, 27.6)):
        assert f5 - 0.05 < frequencies[4][j] < frequencies[3][j]


def test_rigid_theta_blocks_independent_of_n(derived_models):
    """At q = 0, qd = 0 every n gives the textbook rigid arm's theta blocks (1e-12)."""
    rng = np.random.default_rng(61)
    p = random_params(rng)
    theta, theta_d = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
    D_ref, h_ref, dV_ref = rigid_two_link(theta, theta_d, p)
    for n, m in derived_models.items():
        z, zd = np.zeros(m.k), np.zeros(m.k)
        z[:2], zd[:2] = theta, theta_d
        assert max_rel_err(m.mass_matrix(z, p)[:2, :2], D_ref) < 1e-12, n
        assert max_rel_err(m.h(z, zd, p)[:2], h_ref) < 1e-12, n
        assert max_rel_err(m.grad_V(z, p)[:2], dV_ref) < 1e-12, n


def test_cantilever_limit_every_n(derived_models):
    """Light link 2 (rho2 = 1e-9, EI2 keeping its nominal EI/rho), no motor, payload or gravity:
    the 2n locked-joint frequencies are both links' bare cantilever frequencies (1e-7)."""
    rho2 = 1e-9
    p = ArmParams.nominal().replace(m_h=0.0, m_p=0.0, J_h=0.0, J_p=0.0, g=0.0, rho2=rho2,
                                    EI2=530.0 / 1.2 * rho2)
    for n, m in derived_models.items():
        roots = clamped_free_roots(n)
        expected = np.sort(np.concatenate([cantilever_frequencies(roots, p.EI1, p.rho1, p.L1),
                                           cantilever_frequencies(roots, p.EI2, p.rho2, p.L2)]))
        z = np.zeros(m.k)
        z[:2] = (0.4, -1.3)
        np.testing.assert_allclose(m.locked_frequencies(z, p), expected, rtol=1e-7, err_msg=str(n))


@pytest.mark.parametrize("name", ["mass_matrix", "h", "hess_V", "forward_dynamics",
                                  "linearize_inverse", "linearize_plant"])
def test_compiled_matches_casadi_every_n(derived_models, name):
    rng = np.random.default_rng(62)
    for n, m in derived_models.items():
        p = random_params(rng)
        z, zd = random_state(rng, n)
        values = {"z": z, "zd": zd, "z_star": z, "u": rng.uniform(-100, 100, 2),
                  "p": p.as_vector(), "G0": np.full(2, 2000.0), "G1": np.full(2, 400.0),
                  "G2": np.full(2, 30.0)}
        F = m.casadi_function(name)
        args = [values[x] for x in F.name_in()]
        for got, ref in zip(m.compiled(name)(*args), casadi_numeric(F, *args)):
            assert max_rel_err(got, ref) <= 1e-12, n


def test_structure_every_n(derived_models):
    """D SPD, K = 1/2 zd^T D zd, the power identity (FD of D, 1e-6) and the equations of
    motion solved by forward_dynamics (1e-11), for every n."""
    rng = np.random.default_rng(63)
    for n, m in derived_models.items():
        p = random_params(rng)
        z, zd = random_state(rng, n)
        D = m.mass_matrix(z, p)
        assert max_rel_err(D, D.T) < 1e-13 and np.linalg.eigvalsh(D).min() > 0, n
        assert m.energy(z, zd, p)[0] == pytest.approx(0.5 * zd @ D @ zd, rel=1e-12)
        eps = 1e-6
        Ddot = (m.mass_matrix(z + eps * zd, p) - m.mass_matrix(z - eps * zd, p)) / (2 * eps)
        scale = np.abs(zd) @ np.abs(Ddot) @ np.abs(zd)
        assert abs(zd @ m.h(z, zd, p) - 0.5 * zd @ Ddot @ zd) < 1e-6 * scale, n
        u = rng.uniform(-100, 100, 2)
        zdd = m.forward_dynamics(z, zd, u, p)
        res = D @ zdd + m.h(z, zd, p) + m.grad_V(z, p) - np.concatenate([u, np.zeros(2 * n)])
        assert np.max(np.abs(res)) < 1e-11 * np.max(np.abs(D @ zdd)), n
