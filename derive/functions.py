"""The named CasADi functions of the arm model, built from :class:`derive.lagrange.ArmEquations`.

Every function takes the physical parameters ``p`` (12, :data:`derive.PARAM_NAMES`
order) as an input, so a new payload needs no new derivation.  Argument orders
(all vectors are dense columns; k = 2 + 2n, nx = 2k + 2):

=====================  ================================  ==============================
function               inputs                            outputs
=====================  ================================  ==============================
mass_matrix            z[k], p[12]                       D[k,k]
h                      z[k], zd[k], p[12]                h[k]
grad_V                 z[k], p[12]                       grad_V[k]
hess_V                 z[k], p[12]                       hess_V[k,k]
tip_deflection         z[k], p[12]                       tip[2]      (m)
energy                 z[k], zd[k], p[12]                K, V        (J)
dynamics_terms         z[k], zd[k], p[12]                D[k,k], h[k], grad_V[k]
forward_dynamics       z[k], zd[k], u[2], p[12]          zdd[k]   (Cholesky solve of D)
inversion_terms        z[k], zd[k], p[12]                c2[2], D2[2,2], c2_simplified[2]
linearize_inverse      z_star[k], p[12], G0[2], G1[2],   A_tilde[nx,nx], B_tilde[nx,2]
                       G2[2]                             (eq. 3.23)
linearize_plant        z_star[k], p[12]                  A[nx,nx], B[nx,2]  (eq. 5.22)
=====================  ================================  ==============================

D^-1 is never formed: solves use a Cholesky factorisation written into the graph.
"""
from __future__ import annotations

import casadi as ca

from . import PARAM_NAMES
from .lagrange import ArmEquations
from .to_casadi import SympyToCasadi

__all__ = ["cholesky_solve", "build_functions", "FUNCTION_NAMES"]

FUNCTION_NAMES = ("mass_matrix", "h", "grad_V", "hess_V", "tip_deflection", "energy",
                  "dynamics_terms", "forward_dynamics", "inversion_terms",
                  "linearize_inverse", "linearize_plant")


def cholesky_solve(A: ca.SX, B: ca.SX) -> ca.SX:
    """Solve A X = B for symmetric positive definite SX ``A`` by Cholesky, in the graph.

    Parameters
    ----------
    A : casadi.SX, (m, m)
    B : casadi.SX, (m, r)
    """
    m = A.shape[0]
    L = [[None] * m for _ in range(m)]
    for j in range(m):
        s = A[j, j]
        for t in range(j):
            s = s - L[j][t] * L[j][t]
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, m):
            s = A[i, j]
            for t in range(j):
                s = s - L[i][t] * L[j][t]
            L[i][j] = s / L[j][j]
    X = ca.SX(m, B.shape[1])
    for c in range(B.shape[1]):
        y = [None] * m
        for i in range(m):
            s = B[i, c]
            for t in range(i):
                s = s - L[i][t] * y[t]
            y[i] = s / L[i][i]
        for i in reversed(range(m)):
            s = y[i]
            for t in range(i + 1, m):
                s = s - L[t][i] * X[t, c]
            X[i, c] = s / L[i][i]
    return X


def build_functions(eq: ArmEquations) -> dict[str, ca.Function]:
    """Translate the formed equations into the CasADi functions of the module table."""
    n, k = eq.n, eq.k
    nq = 2 * n
    nx = 2 * k + 2
    z, zd = ca.SX.sym("z", k), ca.SX.sym("zd", k)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    s = eq.symbols
    mapping = {**{s.z[i]: z[i] for i in range(k)}, **{s.zd[i]: zd[i] for i in range(k)},
               **{s.params[i]: p[i] for i in range(len(PARAM_NAMES))}}
    conv = SympyToCasadi(mapping)
    D = conv.matrix(eq.mass_matrix)
    h = conv.matrix(eq.h)
    gV = conv.matrix(eq.grad_V)
    HV = conv.matrix(eq.hess_V)
    tip = conv.matrix(eq.tip_deflection)
    K, V = conv(eq.kinetic), conv(eq.potential)

    opts = {"cse": True}
    F = {}

    def add(name, ins, in_names, outs, out_names):
        F[name] = ca.Function(name, ins, outs, in_names, out_names, opts)

    add("mass_matrix", [z, p], ["z", "p"], [D], ["D"])
    add("h", [z, zd, p], ["z", "zd", "p"], [h], ["h"])
    add("grad_V", [z, p], ["z", "p"], [gV], ["grad_V"])
    add("hess_V", [z, p], ["z", "p"], [HV], ["hess_V"])
    add("tip_deflection", [z, p], ["z", "p"], [tip], ["tip"])
    add("energy", [z, zd, p], ["z", "zd", "p"], [K, V], ["K", "V"])
    add("dynamics_terms", [z, zd, p], ["z", "zd", "p"], [D, h, gV], ["D", "h", "grad_V"])

    u = ca.SX.sym("u", 2)
    B1u = ca.vertcat(u, ca.SX.zeros(nq))
    zdd = cholesky_solve(D, B1u - h - gV)
    add("forward_dynamics", [z, zd, u, p], ["z", "zd", "u", "p"], [zdd], ["zdd"])

    # (3.6) and (4.7): theta_dd = c2 + D2 u, with and without the Coriolis/centrifugal terms.
    B1 = ca.vertcat(ca.SX.eye(2), ca.SX.zeros(nq, 2))
    sol = cholesky_solve(D, ca.horzcat(-h - gV, -gV, B1))
    add("inversion_terms", [z, zd, p], ["z", "zd", "p"],
        [sol[:2, 0], sol[:2, 2:4], sol[:2, 1]], ["c2", "D2", "c2_simplified"])

    # (3.23): stabiliser design model of the inverse-controlled arm at z*.
    G0, G1, G2 = ca.SX.sym("G0", 2), ca.SX.sym("G1", 2), ca.SX.sym("G2", 2)
    Ds, Hs = ca.substitute(D, zd, ca.SX.zeros(k)), HV
    D21, D22 = Ds[2:, :2], Ds[2:, 2:]
    Vqth, Kq = Hs[2:, :2], Hs[2:, 2:]
    g0, g1, g2 = ca.diag(G0), ca.diag(G1), ca.diag(G2)
    rhs_q = ca.horzcat(D21 @ g1 - Vqth, -Kq, D21 @ g2, ca.SX.zeros(nq, nq), D21 @ g0, -D21)
    sol_q = cholesky_solve(D22, rhs_q)
    At = ca.SX.zeros(nx, nx)
    At[:k, k:2 * k] = ca.SX.eye(k)
    At[k:k + 2, 0:2] = -g1
    At[k:k + 2, k:k + 2] = -g2
    At[k:k + 2, 2 * k:] = -g0
    At[k + 2:2 * k, :] = sol_q[:, :nx]
    At[2 * k:, 0:2] = ca.SX.eye(2)
    Bt = ca.SX.zeros(nx, 2)
    Bt[k:k + 2, :] = ca.SX.eye(2)
    Bt[k + 2:2 * k, :] = sol_q[:, nx:]
    add("linearize_inverse", [z, p, G0, G1, G2], ["z_star", "p", "G0", "G1", "G2"],
        [At, Bt], ["A_tilde", "B_tilde"])

    # (5.22): plant linearised at z* with the servo-compensator zs' = d theta.
    sol_p = cholesky_solve(Ds, ca.horzcat(-Hs, B1))
    A = ca.SX.zeros(nx, nx)
    A[:k, k:2 * k] = ca.SX.eye(k)
    A[k:2 * k, :k] = sol_p[:, :k]
    A[2 * k:, 0:2] = ca.SX.eye(2)
    B = ca.SX.zeros(nx, 2)
    B[k:2 * k, :] = sol_p[:, k:]
    add("linearize_plant", [z, p], ["z_star", "p"], [A, B], ["A", "B"])
    assert tuple(F) == FUNCTION_NAMES
    return F
