"""Energy balance of the undamped arm along trajectories (scipy DOP853, rtol = atol = 1e-12).

The right-hand side calls the compiled forward_dynamics through ``m.compiled`` (the hot-loop
entry point; test_model.py checks it equals ``m.forward_dynamics``) to keep the runs short.
Energies along the trajectory are evaluated with the compiled ``energy`` batch function.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

TOL = dict(method="DOP853", rtol=1e-12, atol=1e-12)


def _energies(model, Y, pv):
    k = model.k
    K, V = model.compiled("energy").batch(np.ascontiguousarray(Y[:k].T),
                                          np.ascontiguousarray(Y[k:2 * k].T), pv)
    return K[:, 0, 0], V[:, 0, 0]


def test_energy_conserved_without_torque(model2, nominal):
    """u = 0, no damping: K + V constant over 10 s from a random small state near hanging.

    Drift max |E(t) - E(0)| must be < 1e-8 of |E(0)| and < 1e-8 of the largest kinetic
    energy reached (the energy actually exchanged)."""
    rng = np.random.default_rng(2024)
    k = model2.k
    pv = nominal.as_vector()
    fd = model2.compiled("forward_dynamics")
    u0 = np.zeros(2)
    z0 = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(-1e-5, 1e-5, k - 2)])
    zd0 = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(-1e-4, 1e-4, k - 2)])

    def rhs(t, x):
        return np.concatenate([x[k:], fd(x[:k], x[k:], u0, pv)[0][:, 0]])

    sol = solve_ivp(rhs, (0.0, 10.0), np.concatenate([z0, zd0]), **TOL)
    assert sol.status == 0 and sol.t[-1] == 10.0
    K, V = _energies(model2, sol.y, pv)
    E = K + V
    drift = np.max(np.abs(E - E[0]))
    assert K.max() > 0.5               # the arm really swings (J)
    assert np.ptp(V) > 0.5             # energy moves between K and V
    assert drift < 1e-8 * abs(E[0])
    assert drift < 1e-8 * K.max()


def test_work_of_torques_equals_energy_change(model2, nominal):
    """With smooth torques u(t): d(K + V)/dt = u^T theta_dot.  The work W(t) is integrated
    alongside the state; |E(t) - E(0) - W(t)| < 1e-8 max |W| over 3 s."""
    k = model2.k
    pv = nominal.as_vector()
    fd = model2.compiled("forward_dynamics")
    z_star, u_star = model2.equilibrium(np.radians([20.0, 30.0]), nominal)
    amp, freq = np.array([30.0, 8.0]), np.array([2.0, 3.0])

    def torque(t):
        return u_star + amp * np.sin(freq * t)          # starts continuously from u*

    def rhs(t, x):
        z, zd = x[:k], x[k:2 * k]
        u = torque(t)
        return np.concatenate([zd, fd(z, zd, u, pv)[0][:, 0], [u @ zd[:2]]])

    x0 = np.concatenate([z_star, np.zeros(k), [0.0]])
    sol = solve_ivp(rhs, (0.0, 3.0), x0, **TOL)
    assert sol.status == 0
    K, V = _energies(model2, sol.y, pv)
    W = sol.y[-1]
    assert np.max(np.abs(W)) > 10.0                    # a nontrivial amount of work (J)
    assert np.max(np.abs(np.degrees(sol.y[:2] - z_star[:2, None]))) > 5.0  # it moved
    assert np.max(np.abs(K + V - (K[0] + V[0]) - W)) < 1e-8 * np.max(np.abs(W))
