"""Sensors and observers: gains against independent formulas, convergence, noise, quantisation."""
from __future__ import annotations

import casadi as ca
import mpmath
import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from derive.modes import modal_constants
from flexarm_runtime import ArmParams
from flexarm_runtime.hardware import Hardware
from flexarm_runtime.model import load_model
from flexarm_runtime.observer import default_observer_poles, design_observer, plant_linearisation
from flexarm_runtime.sensors import Sensors, measure, output_matrix
from flexarm_runtime.simulate import THETA_STAR, simulate

T = 1e-4


@pytest.fixture(scope="module")
def setup():
    model = load_model(2)
    p = ArmParams.nominal()
    z_star, _ = model.equilibrium(THETA_STAR, p)
    return model, p, z_star


def test_luenberger_places_the_error_poles(setup):
    model, p, z_star = setup
    d = design_observer("luenberger", model, p, z_star, T)
    A, _ = plant_linearisation(model, z_star, p)
    want = np.exp(default_observer_poles(A) * T)
    got = np.linalg.eigvals(d.Ad - d.L @ d.C)
    for w in want:
        assert np.min(np.abs(got - w)) < 1e-8
    assert np.max(np.abs(got)) < 1


def test_kalman_gain_solves_the_discrete_riccati_equation(setup):
    model, p, z_star = setup
    sensors = Sensors(noise_theta=1e-4, noise_strain=1e-3)
    d = design_observer("kalman", model, p, z_star, T, sensors, torque_sigma=2.0, state_sigma=1e-5)
    n = d.Ad.shape[0]
    G = np.hstack([d.Bd, np.eye(n)])
    Q = G @ np.diag([4.0, 4.0] + [1e-10] * n) @ G.T
    R = np.diag([1e-8, 1e-8, 1e-6, 1e-6])
    P = solve_discrete_are(d.Ad.T, d.C.T, Q, R)
    L = d.Ad @ P @ d.C.T @ np.linalg.inv(d.C @ P @ d.C.T + R)     # predictor form
    assert np.allclose(d.L, L, rtol=1e-6, atol=1e-9 * np.max(np.abs(L)))
    assert np.max(np.abs(d.error_poles)) < 1


def _fd_root_curvatures(mc, h=1e-4):
    """Phi_j''(0) of the modes (b_j, sigma_j) of ``mc`` by a one-sided second difference at
    the clamped root (Phi(0) = Phi'(0) = 0), normalised by mpmath quadrature."""
    out = []
    with mpmath.workdps(30):
        for b, s in zip(mc.roots, mc.sigma):
            phi = lambda x: (mpmath.cosh(b * x) - mpmath.cos(b * x)  # noqa: E731
                             - s * (mpmath.sinh(b * x) - mpmath.sin(b * x)))
            norm = mpmath.sqrt(mpmath.quad(lambda x: phi(x) ** 2, [0, 1]))
            out.append(float((2 * phi(0) - 5 * phi(h) + 4 * phi(2 * h) - phi(3 * h)) / h**2 / norm))
    return np.array(out)


def test_strain_rows_are_the_root_curvature_of_the_modes(setup):
    """C's strain rows against w''(0) by finite differences of the derivation's mode shapes."""
    model, p, _ = setup
    C = output_matrix(model, p)
    d2 = _fd_root_curvatures(modal_constants(2))
    np.testing.assert_allclose(C[2, 2:4] * p.L1**2, d2, rtol=1e-6)
    np.testing.assert_allclose(C[3, 4:6] * p.L2**2, d2, rtol=1e-6)
    assert C[0, 0] == C[1, 1] == 1.0 and np.count_nonzero(C) == 6


def test_strain_rows_of_the_loaded_basis_and_an_observer_on_it():
    """The loaded basis's C rows against FD of its own (tip-loaded) mode shapes, per link."""
    model = load_model(2, basis="loaded")
    p = ArmParams.nominal()
    C = output_matrix(model, p)
    links = model.manifest["basis"]["links"]
    for row, cols, link, L in ((2, slice(2, 4), links[0], p.L1), (3, slice(4, 6), links[1], p.L2)):
        d2 = _fd_root_curvatures(modal_constants(2, link["mass_ratio"], link["inertia_ratio"]))
        np.testing.assert_allclose(C[row, cols] * L**2, d2, rtol=1e-6)
    assert not np.allclose(C, output_matrix(load_model(2), p))
    r = simulate("3A", t_end=0.2, basis="loaded",
                 hardware=Hardware(sample_rate=20_000.0, observer="luenberger"))
    assert np.max(np.abs(r.estimation_error)) < 1e-12     # exact start, no noise: exact


def test_quantisation_rounds_each_channel_to_its_step():
    x = ca.SX.sym("x", 2)
    f = ca.Function("m", [x], [measure(np.eye(2), x, np.zeros(2), np.zeros(2), np.array([0.1, 0.0]))])
    y = np.array(f([0.26, 0.26])).ravel()
    assert y[0] == pytest.approx(0.3) and y[1] == 0.26


def test_default_gain_holds_along_the_motion_but_slow_rigid_poles_do_not(setup):
    """Independent linearisations (no loop code): eig(Ad(z) - L C) with L designed at z*.

    With the default poles (slow ones at 300 rad/s) the error decays at every arm
    configuration of the motion; with the rigid error poles at 20 rad/s it grows already
    a few degrees from theta* (docs/REPORT.md).
    """
    from flexarm_runtime.observer import discretise
    model, p, z_star = setup
    A0, _ = plant_linearisation(model, z_star, p)

    def rate(L, C, theta_deg):
        z, _ = model.equilibrium(np.radians(theta_deg), p)
        Ad, _ = discretise(*plant_linearisation(model, z, p), T)
        return np.log(np.max(np.abs(np.linalg.eigvals(Ad - L @ C)))) / T

    good = design_observer("luenberger", model, p, z_star, T)
    for th in ((90, 60), (45, 30), (0, 0), (90, 0)):
        assert rate(good.L, good.C, th) < -100
    slow = design_observer("luenberger", model, p, z_star, T,
                           poles=default_observer_poles(A0, omega_min=20.0))
    assert rate(slow.L, slow.C, (90, 60)) == pytest.approx(-14.0, rel=1e-6)
    assert rate(slow.L, slow.C, (85, 55)) > 0


def test_noise_free_observer_started_right_reproduces_the_full_state_controller():
    """Estimate from t = 0 at the hanging arm's static state, the truth's start: nothing differs."""
    full = simulate("3A", t_end=0.5, hardware=Hardware(sample_rate=20_000.0))
    obs = simulate("3A", t_end=0.5, hardware=Hardware(sample_rate=20_000.0, observer="luenberger"))
    assert np.max(np.abs(obs.trajectory.z - full.trajectory.z)) < 1e-12
    assert np.max(np.abs(obs.estimation_error)) < 1e-12


def test_estimate_converges_from_a_wrong_start(kind="luenberger"):
    """A wrong initial estimate during 3A's motion (tracking on the exact state) dies out."""
    from flexarm_runtime.command import tracking_gains
    from flexarm_runtime.digital import digital_loop, initial_state, pack_params, run_digital
    from flexarm_runtime.simulate import TRACKING_POLES, _inverse_design
    model, p = load_model(2), ArmParams.nominal()
    hw = Hardware(sample_rate=20_000.0, observer=kind, observer_scope="stabiliser")
    d = _inverse_design(model, p, 2.0, None)
    loop = digital_loop(model, "inverse", hw.sample_period, observer=True, split_delay=False,
                        command_poles=(-2.0, -2 + 2j, -2 - 2j))
    obs = design_observer(kind, model, p, d.z_star, hw.sample_period)
    P = pack_params(loop, plant=p, p_inv=p, theta_star=THETA_STAR, stabiliser=d, hardware=hw,
                    observer=obs, gains=tracking_gains(TRACKING_POLES), may_switch=False)
    x_hat0 = np.zeros(2 * model.k)
    x_hat0[2:6] = [5e-3, -2e-3, 3e-3, 1e-3]          # modal coordinates, m
    run = run_digital(loop, initial_state(loop, model.k, x_hat0=x_hat0), P, 1.0)
    S = loop.state
    err = S.unpack(run.X, "xh") - np.hstack([S.unpack(run.X, "z"), S.unpack(run.X, "zd")])
    size = np.max(np.abs(err[:, 2:6]), axis=1)
    assert size[0] == pytest.approx(5e-3)
    # slowest error pole -210 /s: down to rounding within 0.2 s ...
    assert np.min(size[150:300]) < 1e-10 * size[0]
    # ... and then (a finding, docs/REPORT.md) rounding regrows where the frozen error
    # dynamics along the motion are unstable, but stays small over this 1 s
    assert size[-1] < 1e-2 * size[0]


def _doubling_dare(A, C, Q, R, iters=80):
    """Filter DARE by the structure-preserving doubling algorithm (independent of scipy's QZ)."""
    n = A.shape[0]
    Ak, G, H, I = A.T.copy(), C.T @ np.linalg.solve(R, C), Q.copy(), np.eye(n)
    for _ in range(iters):
        W = I + G @ H
        WA, WG = np.linalg.solve(W, Ak), np.linalg.solve(W, G)
        Ak, G, H_new = Ak @ WA, G + Ak @ WG @ Ak.T, H + Ak.T @ H @ WA
        done = np.max(np.abs(H_new - H)) <= 1e-15 * np.max(np.abs(H_new))
        H = H_new
        if done:
            break
    return H


def test_kalman_filter_is_slow_in_one_mode_whatever_the_weights(setup):
    """The steady-state filter leaves a slow error mode near -1 /s (docs/REPORT.md). An
    independent doubling solution of the Riccati equation gives the same gain: the slowness
    is the optimal filter's, not rounding."""
    model, p, z_star = setup
    d = design_observer("kalman", model, p, z_star, T)
    n = d.Ad.shape[0]
    G = np.hstack([d.Bd, np.eye(n)])
    Q = G @ np.diag([1.0, 1.0] + [1e-12] * n) @ G.T
    R = np.diag(Sensors().effective_variance())
    P = _doubling_dare(d.Ad, d.C, Q, R)
    L = d.Ad @ P @ d.C.T @ np.linalg.inv(d.C @ P @ d.C.T + R)
    assert np.allclose(L, d.L, rtol=1e-5, atol=1e-7 * np.max(np.abs(L)))
    rates = []
    for torque_sigma, state_sigma in ((1.0, 1e-6), (10.0, 1e-3)):
        d = design_observer("kalman", model, p, z_star, T, torque_sigma=torque_sigma,
                            state_sigma=state_sigma)
        rates.append(np.log(np.max(np.abs(d.error_poles))) / T)
    assert all(-3.0 < r < 0 for r in rates), rates


def test_noise_is_seeded_and_reaches_the_estimate():
    def run(seed, sigma=1e-5):
        hw = Hardware(sample_rate=20_000.0, observer="kalman", observer_start_deg=360.0,
                      sensors=Sensors(noise_theta=sigma, noise_strain=10 * sigma, seed=seed))
        return simulate("3A", t_end=0.05, hardware=hw).estimation_error
    a, b, c, quiet = run(1), run(1), run(2), run(1, 0.0)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert 0 < np.max(np.abs(a[:, :2] - quiet[:, :2])) < 1e-4   # the filter averages 1e-5 rad noise


def test_ekf_step_at_z_star_is_the_steady_state_kalman_filter(setup):
    """At (z*, u*) with the steady-state prior, one EKF step gives dlqe's gain and keeps P."""
    from flexarm_runtime.digital import _ekf_gain
    model, p, z_star = setup
    d = design_observer("ekf", model, p, z_star, T)
    k = model.k
    _, u_star = model.equilibrium(THETA_STAR, p)
    xo, uo, pp = ca.SX.sym("xo", 2 * k), ca.SX.sym("uo", 2), ca.SX.sym("p", 12)
    fd = model.casadi_function("forward_dynamics")
    f_obs = ca.Function("f", [xo, uo, pp], [ca.vertcat(xo[k:], fd(xo[:k], xo[k:], uo, pp))])
    ps = {"P0": ca.DM(d.P.ravel(order="F")), "Rk": ca.DM(d.R.ravel(order="F")),
          "Qk": ca.DM(d.Q.ravel(order="F"))}
    xs = {"ob": 0, "cov": ca.DM.zeros((2 * k) ** 2)}
    x_star = np.concatenate([z_star, np.zeros(k)])
    K, P_next = _ekf_gain(f_obs, ca.DM(x_star), ca.DM(u_star), ca.DM(p.as_vector()), ps, xs,
                          ca.DM(d.C), T, 2 * k)
    K, P_next = np.array(ca.evalf(K)), np.array(ca.evalf(P_next)).reshape(2 * k, 2 * k, order="F")
    assert np.allclose(K, d.L, rtol=1e-6, atol=1e-8 * np.max(np.abs(d.L)))
    assert np.allclose(P_next, d.P, rtol=1e-6, atol=1e-8 * np.max(np.abs(d.P)))


def test_ekf_captures_3b_with_noise_that_defeats_the_constant_gain():
    """sigma_theta = 1e-6 rad, sigma_kappa = 1e-5 1/m per sample at 100 kHz, measured variables
    only: the EKF settles 3B (the Luenberger gain fails above 7.75e-7 rad, docs/REPORT.md)."""
    r = simulate("3B", hardware=Hardware(observer="ekf",
                                        sensors=Sensors(noise_theta=1e-6, noise_strain=1e-5)))
    assert r.metrics["outcome"] == "ok" and r.metrics["t_settle"] is not None
    assert np.max(np.abs(r.estimation_error[:, 2:])) < 1e-4       # tips, m
