"""The compiled n=2 model: agreement with CasADi, structure of D and h, static equilibrium."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import least_squares

from derive.functions import FUNCTION_NAMES
from flexarm_testutils import (GAINS, THETA_STAR, casadi_numeric, central_jacobian,
                               max_rel_err, random_params, random_state)


def _inputs(name_list, k, rng):
    """Random numeric values for a function's named inputs."""
    p = random_params(rng)
    z, zd = random_state(rng, (k - 2) // 2)
    values = {"z": z, "zd": zd, "z_star": z, "u": rng.uniform(-200, 200, 2), "p": p.as_vector(),
              "G0": GAINS[0] * rng.uniform(0.5, 1.5, 2), "G1": GAINS[1] * rng.uniform(0.5, 1.5, 2),
              "G2": GAINS[2] * rng.uniform(0.5, 1.5, 2)}
    return [values[n] for n in name_list]


# --- 2. compiled library == CasADi's own evaluation ------------------------------------


@pytest.mark.parametrize("name", FUNCTION_NAMES)
def test_compiled_matches_casadi(model2, name):
    """Every function, 5 random points: |compiled - CasADi| <= 1e-12 max|CasADi| per output;
    the batch entry point gives the same as 5 single calls (bitwise)."""
    rng = np.random.default_rng(list(FUNCTION_NAMES).index(name) + 100)
    F = model2.casadi_function(name)
    cf = model2.compiled(name)
    assert [x[0] for x in cf.inputs] == F.name_in()
    assert [x[0] for x in cf.outputs] == F.name_out()
    points = [_inputs(F.name_in(), model2.k, rng) for _ in range(5)]
    singles = []
    for args in points:
        ref = casadi_numeric(F, *args)
        got = cf(*args)
        singles.append(got)
        assert len(got) == len(ref) == F.n_out()
        for g, r in zip(got, ref):
            assert g.shape == r.shape
            assert np.all(np.isfinite(g))
            assert max_rel_err(g, r) <= 1e-12
    batch = cf.batch(*[np.stack([a[i] for a in points]) for i in range(F.n_in())])
    for j in range(F.n_out()):
        assert batch[j].shape == (5, *singles[0][j].shape)
        for t in range(5):
            np.testing.assert_array_equal(batch[j][t], singles[t][j])


def test_batch_broadcasts_1d_inputs(model2, nominal):
    """A 1-D input of batch is used for every point (stride 0)."""
    rng = np.random.default_rng(5)
    zs = np.stack([random_state(rng, 2)[0] for _ in range(4)])
    (D,) = model2.compiled("mass_matrix").batch(zs, nominal.as_vector())
    for t in range(4):
        np.testing.assert_array_equal(D[t], model2.mass_matrix(zs[t], nominal))


def test_methods_match_casadi_functions(model2):
    """The Model methods (shape handling on top of the C) agree with the SX functions (1e-12)."""
    rng = np.random.default_rng(6)
    p = random_params(rng)
    z, zd = random_state(rng, 2)
    u = rng.uniform(-100, 100, 2)
    pv = p.as_vector()
    cf = model2.casadi_function
    assert max_rel_err(model2.mass_matrix(z, p), casadi_numeric(cf("mass_matrix"), z, pv)[0]) < 1e-12
    assert max_rel_err(model2.h(z, zd, p), casadi_numeric(cf("h"), z, zd, pv)[0].ravel()) < 1e-12
    assert max_rel_err(model2.grad_V(z, p), casadi_numeric(cf("grad_V"), z, pv)[0].ravel()) < 1e-12
    assert max_rel_err(model2.hess_V(z, p), casadi_numeric(cf("hess_V"), z, pv)[0]) < 1e-12
    assert max_rel_err(model2.tip_deflection(z, p),
                       casadi_numeric(cf("tip_deflection"), z, pv)[0].ravel()) < 1e-12
    assert max_rel_err(model2.forward_dynamics(z, zd, u, p),
                       casadi_numeric(cf("forward_dynamics"), z, zd, u, pv)[0].ravel()) < 1e-12
    K, V = casadi_numeric(cf("energy"), z, zd, pv)
    assert np.allclose(model2.energy(z, zd, p), (K[0, 0], V[0, 0]), rtol=1e-12, atol=0)
    D, h, gV = casadi_numeric(cf("dynamics_terms"), z, zd, pv)
    assert max_rel_err(D, model2.mass_matrix(z, p)) < 1e-12
    assert max_rel_err(h.ravel(), model2.h(z, zd, p)) < 1e-12
    assert max_rel_err(gV.ravel(), model2.grad_V(z, p)) < 1e-12


# --- 3. D(z) symmetric positive definite; power identity ---------------------------------


def test_mass_matrix_symmetric_positive_definite(model2):
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = random_params(rng)
        z, zd = random_state(rng, 2, q_scale=0.05)
        D = model2.mass_matrix(z, p)
        assert max_rel_err(D, D.T) < 1e-13
        eig = np.linalg.eigvalsh((D + D.T) / 2)
        assert eig.min() > 1e-6 * eig.max() and eig.min() > 0
        # D is the Hessian of K in zd: K = 1/2 zd^T D zd exactly
        K, _ = model2.energy(z, zd, p)
        assert K == pytest.approx(0.5 * zd @ D @ zd, rel=1e-12)


@pytest.mark.parametrize("seed", [41, 42, 43, 44])
def test_power_identity_zd_h_equals_half_zd_Ddot_zd(model2, seed):
    """zd^T h = 1/2 zd^T Ddot zd with Ddot = sum_l dD/dz_l zd_l by CasADi AD (1e-10) and by
    central differences of the compiled D along zd (1e-6)."""
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    z, zd = random_state(rng, 2)
    k = model2.k
    zs, zds, ps = ca.SX.sym("z", k), ca.SX.sym("zd", k), ca.SX.sym("p", 12)
    D = model2.casadi_function("mass_matrix")(zs, ps)
    Ddot_fun = ca.Function("Ddot", [zs, zds, ps], [ca.reshape(
        ca.jtimes(ca.vec(D), zs, zds), k, k)])
    Ddot_ad = casadi_numeric(Ddot_fun, z, zd, p.as_vector())[0]
    eps = 1e-6
    Ddot_fd = (model2.mass_matrix(z + eps * zd, p) - model2.mass_matrix(z - eps * zd, p)) / (2 * eps)
    lhs = zd @ model2.h(z, zd, p)
    scale = abs(zd) @ np.abs(Ddot_ad) @ abs(zd)       # size of the terms that cancel
    assert abs(lhs - 0.5 * zd @ Ddot_ad @ zd) < 1e-10 * scale
    assert abs(lhs - 0.5 * zd @ Ddot_fd @ zd) < 1e-6 * scale
    assert max_rel_err(Ddot_fd, Ddot_ad) < 1e-6


@pytest.mark.parametrize("seed", [45, 46])
def test_h_from_energy_by_finite_differences(model2, seed):
    """h = (d(D zd)/dz) zd - dK/dz, both terms from central differences of the compiled
    D and K (not from h), 1e-6 relative."""
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    z, zd = random_state(rng, 2)
    eps = 1e-6
    Ddot = (model2.mass_matrix(z + eps * zd, p) - model2.mass_matrix(z - eps * zd, p)) / (2 * eps)
    dK = central_jacobian(lambda x: np.array([model2.energy(x, zd, p)[0]]), z, eps).ravel()
    assert max_rel_err(model2.h(z, zd, p), Ddot @ zd - dK) < 1e-6
    # h is quadratic in zd
    assert max_rel_err(model2.h(z, 3 * zd, p), 9 * model2.h(z, zd, p)) < 1e-12
    assert np.all(model2.h(z, np.zeros(6), p) == 0)


def test_forward_dynamics_solves_equations_of_motion(model2):
    """D zdd + h + dV/dz = B1 u with B1 = [I2; 0] (1e-12 of the largest term)."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        p = random_params(rng)
        z, zd = random_state(rng, 2)
        u = rng.uniform(-300, 300, 2)
        zdd = model2.forward_dynamics(z, zd, u, p)
        D, h, gV = model2.mass_matrix(z, p), model2.h(z, zd, p), model2.grad_V(z, p)
        B1u = np.concatenate([u, np.zeros(4)])
        scale = max(np.max(np.abs(D @ zdd)), np.max(np.abs(h)), np.max(np.abs(gV)), np.max(np.abs(u)))
        assert np.max(np.abs(D @ zdd + h + gV - B1u)) < 1e-12 * scale


def test_inversion_terms(model2):
    """theta_dd = c2 + D2 u equals forward_dynamics' theta rows; D2 = (D^-1)_theta-theta;
    c2_simplified = (D^-1 (-dV/dz))_theta (numpy linear algebra, 1e-11)."""
    rng = np.random.default_rng(9)
    F = model2.compiled("inversion_terms")
    for _ in range(5):
        p = random_params(rng)
        z, zd = random_state(rng, 2)
        u = rng.uniform(-300, 300, 2)
        c2, D2, c2s = F(z, zd, p.as_vector())
        c2, c2s = c2.ravel(), c2s.ravel()
        D = model2.mass_matrix(z, p)
        assert max_rel_err(c2 + D2 @ u, model2.forward_dynamics(z, zd, u, p)[:2]) < 1e-11
        assert max_rel_err(D2, np.linalg.inv(D)[:2, :2]) < 1e-11
        assert max_rel_err(c2s, np.linalg.solve(D, -model2.grad_V(z, p))[:2]) < 1e-11
        assert max_rel_err(c2, np.linalg.solve(D, -model2.h(z, zd, p) - model2.grad_V(z, p))[:2]) < 1e-11


# --- 7. static equilibrium at theta* = (90 deg, 60 deg) ------------------------------------


def test_static_equilibrium_nominal(model2, nominal):
    """PARAMETERS.md: u* ~ (185.7, 18.7) N m, tip deflections ~ (-3.11, -0.72) cm
    (tolerances: half a unit of the last quoted digit)."""
    z_star, u_star = model2.equilibrium(THETA_STAR, nominal)
    np.testing.assert_array_equal(z_star[:2], THETA_STAR)
    np.testing.assert_allclose(u_star, [185.7, 18.7], atol=0.05)
    np.testing.assert_allclose(model2.tip_deflection(z_star, nominal) * 100, [-3.11, -0.72], atol=0.005)
    gV = model2.grad_V(z_star, nominal)
    assert np.max(np.abs(gV[2:])) < 1e-9 * np.max(np.abs(gV))     # dV/dq = 0
    np.testing.assert_allclose(u_star, gV[:2], rtol=1e-14)
    # an equilibrium holds still: forward_dynamics(z*, 0, u*) = 0
    zdd = model2.forward_dynamics(z_star, np.zeros(6), u_star, nominal)
    assert np.max(np.abs(zdd)) < 1e-9


def test_equilibrium_against_independent_solver(model2):
    """q* from scipy least_squares on dV/dq = 0 (started at q = 0) equals the Newton
    result of Model.equilibrium at random angles and parameters (1e-9 m)."""
    rng = np.random.default_rng(10)
    for _ in range(3):
        p = random_params(rng)
        theta = rng.uniform(-np.pi, np.pi, 2)
        z_star, u_star = model2.equilibrium(theta, p)
        sol = least_squares(lambda q: model2.grad_V(np.concatenate([theta, q]), p)[2:],
                            np.zeros(4), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        np.testing.assert_allclose(z_star[2:], sol.x, atol=1e-9)
        np.testing.assert_allclose(u_star, model2.grad_V(np.concatenate([theta, sol.x]), p)[:2],
                                   rtol=1e-9, atol=1e-9)
        # it is the minimum of V over q: the q-block of the Hessian is positive definite
        assert np.linalg.eigvalsh(model2.hess_V(z_star, p)[2:, 2:]).min() > 0


def test_locked_frequencies_nominal(model2, nominal):
    """PARAMETERS.md, n = 2: sqrt(eig(D22^-1 K_q)) at z* ~ 13.0, 28.5, 113.6, 236.3 rad/s
    (0.05 rad/s); cross-checked with numpy eig of D22^-1 K_q (1e-9 relative)."""
    z_star, _ = model2.equilibrium(THETA_STAR, nominal)
    w = model2.locked_frequencies(z_star, nominal)
    np.testing.assert_allclose(w, [13.0, 28.5, 113.6, 236.3], atol=0.05)
    D, H = model2.mass_matrix(z_star, nominal), model2.hess_V(z_star, nominal)
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(D[2:, 2:], H[2:, 2:])).real)
    np.testing.assert_allclose(w, np.sqrt(lam), rtol=1e-9)


# --- bad shapes at the batch entry point ------------------------------------------------

_BATCH_PROBE = r"""
import numpy as np
from flexarm_runtime import ArmParams, load_model
m = load_model(2)
p = ArmParams.nominal().as_vector()
cases = {
    "rows_disagree": lambda: m.compiled("h").batch(np.zeros((10, 6)), np.ones((3, 6)), p),
    "too_few_columns": lambda: m.compiled("mass_matrix").batch(np.zeros((4, 5)), p),
}
for name, call in cases.items():
    try:
        call()
        print(name, "no-error")
    except ValueError:
        print(name, "ValueError")
"""


def test_batch_rejects_inputs_that_do_not_match_the_function():
    """CompiledFunction.batch must refuse inputs whose row counts disagree or whose width is
    not the input's size, instead of letting the C read past the end of the numpy buffers.

    Run in a subprocess: the unchecked call is an out-of-bounds read that could crash the
    interpreter.  (Fails at the time of writing: batch returns garbage, e.g. NaN rows.)"""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _BATCH_PROBE], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, f"probe crashed (rc={proc.returncode}): {proc.stderr[-2000:]}"
    results = dict(line.split() for line in proc.stdout.strip().splitlines())
    assert results == {"rows_disagree": "ValueError", "too_few_columns": "ValueError"}, results
