"""Derivatives three ways: SymPy symbolic, CasADi algorithmic (on the shipped SX functions)
and central finite differences of the compiled library.

Tolerances (norm-relative, max |a - b| / max |b|):
  SymPy vs CasADi vs compiled closed form ............ 1e-9  (both exact; float rounding)
  finite differences ................................. 1e-6  (central, step 1e-6 rad or m)
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from flexarm_testutils import (GAINS, THETA_STAR, casadi_numeric, central_jacobian,
                               max_rel_err, random_params, random_state)

EXACT = 1e-9
FD = 1e-6
STEP = 1e-6


def _points(seed, count, n=2):
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(count):
        p = random_params(rng)
        z, zd = random_state(rng, n)
        zdd = rng.normal(0.0, 5.0, 2 + 2 * n)
        pts.append((z, zd, zdd, p))
    return pts


# --- d2V/dz2 --------------------------------------------------------------------------


@pytest.mark.parametrize("z, zd, zdd, p", _points(11, 3))
def test_hessian_of_V(model2, sympy_n2, z, zd, zdd, p):
    k = model2.k
    pv = p.as_vector()
    sym = sympy_n2.hess_V(z, pv)                                   # sp.hessian(V, z)
    zs, ps = ca.SX.sym("z", k), ca.SX.sym("p", 12)
    V = model2.casadi_function("energy")(zs, ca.SX.zeros(k), ps)[1]
    gV = model2.casadi_function("grad_V")(zs, ps)
    ad_hess = casadi_numeric(ca.Function("H", [zs, ps], [ca.hessian(V, zs)[0]]), z, pv)[0]
    ad_jac = casadi_numeric(ca.Function("J", [zs, ps], [ca.jacobian(gV, zs)]), z, pv)[0]
    compiled = model2.hess_V(z, p)
    fd = central_jacobian(lambda x: model2.grad_V(x, p), z, STEP)

    assert max_rel_err(ad_hess, sym) < EXACT
    assert max_rel_err(ad_jac, sym) < EXACT
    assert max_rel_err(compiled, sym) < EXACT
    assert max_rel_err(fd, sym) < FD
    assert max_rel_err(compiled, compiled.T) < 1e-12   # a Hessian is symmetric


def test_grad_V_is_derivative_of_V(model2):
    """dV/dz of the compiled library equals FD of the compiled energy's V (1e-7)."""
    rng = np.random.default_rng(12)
    for _ in range(3):
        p = random_params(rng)
        z, _ = random_state(rng, 2)
        fd = central_jacobian(lambda x: np.array([model2.energy(x, np.zeros(6), p)[1]]), z, 1e-5)
        assert max_rel_err(fd.ravel(), model2.grad_V(z, p)) < 1e-7


# --- Jacobians of the residual r(z, zd, zdd) = D zdd + h + dV/dz -------------------------


def _residual(model, z, zd, zdd, p):
    return model.mass_matrix(z, p) @ zdd + model.h(z, zd, p) + model.grad_V(z, p)


@pytest.mark.parametrize("z, zd, zdd, p", _points(13, 3))
def test_residual_jacobians(model2, sympy_n2, z, zd, zdd, p):
    k = model2.k
    pv = p.as_vector()
    sym_z, sym_zd = sympy_n2.jacobians(z, zd, zdd, pv)

    zs, zds, zdds = (ca.SX.sym(s, k) for s in ("z", "zd", "zdd"))
    ps = ca.SX.sym("p", 12)
    r = (model2.casadi_function("mass_matrix")(zs, ps) @ zdds
         + model2.casadi_function("h")(zs, zds, ps) + model2.casadi_function("grad_V")(zs, ps))
    jac = ca.Function("residual_jac", [zs, zds, zdds, ps], [ca.jacobian(r, zs), ca.jacobian(r, zds)])
    ad_z, ad_zd = casadi_numeric(jac, z, zd, zdd, pv)
    fd_z = central_jacobian(lambda x: _residual(model2, x, zd, zdd, p), z, STEP)
    fd_zd = central_jacobian(lambda x: _residual(model2, z, x, zdd, p), zd, STEP)

    assert max_rel_err(ad_z, sym_z) < EXACT
    assert max_rel_err(ad_zd, sym_zd) < EXACT
    assert max_rel_err(fd_z, sym_z) < FD
    assert max_rel_err(fd_zd, sym_zd) < FD
    # d r / d zdd = D, and the symbolic values themselves agree with the library's
    D, h, gV, tip, K, V = sympy_n2.values(z, zd, pv)
    assert max_rel_err(model2.mass_matrix(z, p), D) < EXACT
    assert max_rel_err(model2.h(z, zd, p), h) < EXACT
    assert max_rel_err(model2.grad_V(z, p), gV) < EXACT
    assert max_rel_err(model2.tip_deflection(z, p), tip) < EXACT
    assert np.allclose(model2.energy(z, zd, p), (K, V), rtol=1e-12, atol=1e-12 * abs(V))


# --- A_tilde, B_tilde (3.23): the inverse-controlled arm linearised at z* ---------------


def _inverse_closed_loop(model, z_star, p, G0, G1, G2):
    """Nonlinear closed loop of the exact inverse controller, state (dth, dq, dthd, dqd, w).

    theta_dd = -G2 dthd - G1 dth - G0 w + v exactly; q_dd from the plant's q rows
    D21 theta_dd + D22 q_dd + h_q + dV/dq = 0; w' = dth.
    """
    k = model.k

    def f(x, v):
        z, zd, w = z_star + x[:k], x[k:2 * k], x[2 * k:]
        th_dd = -G2 * zd[:2] - G1 * x[:2] - G0 * w + v
        D = model.mass_matrix(z, p)
        rhs = -D[2:, :2] @ th_dd - model.h(z, zd, p)[2:] - model.grad_V(z, p)[2:]
        q_dd = np.linalg.solve(D[2:, 2:], rhs)
        return np.concatenate([zd, th_dd, q_dd, x[:2]])
    return f


def _gains(rng):
    """Per-joint different gains so a transposed or swapped diagonal would show."""
    return tuple(g * rng.uniform(0.5, 1.5, 2) for g in GAINS)


@pytest.mark.parametrize("seed", [21, 22, 23])
def test_linearize_inverse_against_closed_loop(model2, sympy_n2, seed):
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    theta_star = THETA_STAR + rng.uniform(-0.5, 0.5, 2)
    G0, G1, G2 = _gains(rng)
    k, nq = model2.k, model2.k - 2
    nx = 2 * k + 2
    z_star, _ = model2.equilibrium(theta_star, p)
    A, B = model2.linearize_inverse(z_star, p, G0, G1, G2)
    assert A.shape == (nx, nx) and B.shape == (nx, 2)

    # (a) central FD of the nonlinear closed loop (compiled D, h, dV/dz), at x = 0, v = 0
    f = _inverse_closed_loop(model2, z_star, p, G0, G1, G2)
    x0, v0 = np.zeros(nx), np.zeros(2)
    assert np.max(np.abs(f(x0, v0))) < 1e-8          # z* is an equilibrium of the loop
    A_fd = central_jacobian(lambda x: f(x, v0), x0, STEP)
    B_fd = central_jacobian(lambda v: f(x0, v), v0, STEP)
    assert max_rel_err(A, A_fd) < FD
    assert max_rel_err(B, B_fd) < FD

    # (b) CasADi AD of the same closed loop built from the shipped SX functions
    xs, vs = ca.SX.sym("x", nx), ca.SX.sym("v", 2)
    ps = ca.SX.sym("p", 12)
    zs, zds, ws = z_star + xs[:k], xs[k:2 * k], xs[2 * k:]
    th_dd = -G2 * zds[:2] - G1 * xs[:2] - G0 * ws + vs
    D = model2.casadi_function("mass_matrix")(zs, ps)
    rhs = (-D[2:, :2] @ th_dd - model2.casadi_function("h")(zs, zds, ps)[2:]
           - model2.casadi_function("grad_V")(zs, ps)[2:])
    xdot = ca.vertcat(zds, th_dd, ca.solve(D[2:, 2:], rhs), xs[:2])
    lin = ca.Function("lin", [xs, vs, ps], [ca.jacobian(xdot, xs), ca.jacobian(xdot, vs)])
    A_ad, B_ad = casadi_numeric(lin, x0, v0, p.as_vector())
    assert max_rel_err(A, A_ad) < EXACT
    assert max_rel_err(B, B_ad) < EXACT

    # (c) SymPy: linearise the implicit q rows with the symbolic residual Jacobians
    Jz, Jzd = sympy_n2.jacobians(z_star, np.zeros(k), np.zeros(k), p.as_vector())
    Dn = sympy_n2.values(z_star, np.zeros(k), p.as_vector())[0]
    th_dd_x = np.hstack([-np.diag(G1), np.zeros((2, nq)), -np.diag(G2), np.zeros((2, nq)),
                         -np.diag(G0)])                                   # d theta_dd / dx
    dz_x = np.hstack([np.eye(k), np.zeros((k, k + 2))])
    dzd_x = np.hstack([np.zeros((k, k)), np.eye(k), np.zeros((k, 2))])
    q_dd_x = -np.linalg.solve(Dn[2:, 2:], Dn[2:, :2] @ th_dd_x + Jz[2:] @ dz_x + Jzd[2:] @ dzd_x)
    q_dd_v = -np.linalg.solve(Dn[2:, 2:], Dn[2:, :2])
    A_sym = np.vstack([dzd_x, th_dd_x, q_dd_x, np.hstack([np.eye(2), np.zeros((2, nx - 2))])])
    B_sym = np.vstack([np.zeros((k, 2)), np.eye(2), q_dd_v, np.zeros((2, 2))])
    assert max_rel_err(A, A_sym) < EXACT
    assert max_rel_err(B, B_sym) < EXACT


# --- (A, B) of (5.22): the plant linearised at z* with the servo state zs' = d theta -----


@pytest.mark.parametrize("seed", [31, 32])
def test_linearize_plant(model2, sympy_n2, seed):
    rng = np.random.default_rng(seed)
    p = random_params(rng)
    theta_star = THETA_STAR + rng.uniform(-0.5, 0.5, 2)
    k = model2.k
    nx = 2 * k + 2
    z_star, u_star = model2.equilibrium(theta_star, p)
    A, B = model2.linearize_plant(z_star, p)

    def f(x, du):
        zdd = model2.forward_dynamics(z_star + x[:k], x[k:2 * k], u_star + du, p)
        return np.concatenate([x[k:2 * k], zdd, x[:2]])

    x0, u0 = np.zeros(nx), np.zeros(2)
    assert np.max(np.abs(f(x0, u0))) < 1e-8
    A_fd = central_jacobian(lambda x: f(x, u0), x0, STEP)
    B_fd = central_jacobian(lambda du: f(x0, du), u0, 1e-3)   # linear in u: any step
    assert max_rel_err(A, A_fd) < FD
    assert max_rel_err(B, B_fd) < FD

    # CasADi AD of forward_dynamics (its in-graph Cholesky solve)
    zs, zds, us, ps = ca.SX.sym("z", k), ca.SX.sym("zd", k), ca.SX.sym("u", 2), ca.SX.sym("p", 12)
    zdd = model2.casadi_function("forward_dynamics")(zs, zds, us, ps)
    lin = ca.Function("lin", [zs, zds, us, ps],
                      [ca.jacobian(zdd, zs), ca.jacobian(zdd, zds), ca.jacobian(zdd, us)])
    Jz, Jzd, Ju = casadi_numeric(lin, z_star, np.zeros(k), u_star, p.as_vector())
    A_ad = np.zeros((nx, nx))
    A_ad[:k, k:2 * k] = np.eye(k)
    A_ad[k:2 * k, :k], A_ad[k:2 * k, k:2 * k] = Jz, Jzd
    A_ad[2 * k:, :2] = np.eye(2)
    assert max_rel_err(A, A_ad) < EXACT
    assert max_rel_err(B[k:2 * k], Ju) < EXACT
    assert np.all(B[:k] == 0) and np.all(B[2 * k:] == 0)

    # SymPy: D dzdd + (dr/dz) dz + (dr/dzd) dzd = B1 du
    Jz_s, Jzd_s = sympy_n2.jacobians(z_star, np.zeros(k), np.zeros(k), p.as_vector())
    Dn = sympy_n2.values(z_star, np.zeros(k), p.as_vector())[0]
    assert max_rel_err(A[k:2 * k, :k], -np.linalg.solve(Dn, Jz_s)) < EXACT
    assert np.all(A[k:2 * k, k:2 * k] == 0)          # no damping: h is quadratic in zd
    assert np.max(np.abs(Jzd_s)) < 1e-12 * np.max(np.abs(Jz_s))
    B1 = np.vstack([np.eye(2), np.zeros((k - 2, 2))])
    assert max_rel_err(B[k:2 * k], np.linalg.solve(Dn, B1)) < EXACT
