"""Controllers: stabiliser designs, tracking gains, command generator, inversion terms, and an
independent NumPy/SciPy re-implementation of case 3B's first phase.

Pole sets are compared as multisets (python-control's test style): every requested pole must be
matched by a distinct computed one, distance relative to max(1, |pole|) below the stated tolerance.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

import flexarm_runtime.simulate as simulate_mod
import flexarm_runtime.stabilizer as stabilizer_mod
from flexarm_runtime import ArmParams
from flexarm_runtime.cases import get_case
from flexarm_runtime.command import characteristic, tracking_gains
from flexarm_runtime.controllers import AdaptiveDesign
from flexarm_runtime.simulate import THETA_STAR, TRACKING_POLES, simulate
from flexarm_runtime.stabilizer import (design_inverse_stabiliser, design_plant_stabiliser,
                                        pole_mismatch)

#: Relative tolerance on placed poles.  Double poles (-10 and -10 +- 10j appear twice) are
#: sensitive to rounding (~sqrt(eps) * scale ~ 1e-7), so 1e-6 is tight yet safe.
POLE_TOL = 1e-6


def multiset_distance(got, want) -> float:
    """Greedy nearest-pole matching without replacement (independent of the library's
    pole_mismatch, which uses an optimal assignment).  Returns the largest relative distance."""
    got = list(np.asarray(got, complex))
    want = np.asarray(want, complex)
    assert len(got) == len(want), (len(got), len(want))
    worst = 0.0
    # Match the most isolated poles first is unnecessary here: the sets are well separated
    # compared to POLE_TOL (closest distinct poles are 10 apart).
    for w in want:
        d = [abs(g - w) / max(1.0, abs(w)) for g in got]
        j = int(np.argmin(d))
        worst = max(worst, d[j])
        got.pop(j)
    return worst


def s_theta():
    """S_theta of (3.23): the tracking poles, each once per joint."""
    return np.array([-10, -10, -10 + 10j, -10 + 10j, -10 - 10j, -10 - 10j], complex)


@pytest.fixture(scope="module")
def design_3b(model2, nominal):
    return design_inverse_stabiliser(model2, nominal, THETA_STAR, tracking_gains(TRACKING_POLES),
                                     shift=2.0)


# ---------------------------------------------------------------- gains and polynomials

def test_tracking_gains_from_poles():
    """(s + 10)((s + 10)^2 + 100) = s^3 + 30 s^2 + 400 s + 2000 -> G0, G1, G2 = 2000, 400, 30."""
    G0, G1, G2 = tracking_gains((-10, -10 + 10j, -10 - 10j))
    np.testing.assert_allclose(G0, [2000, 2000], rtol=1e-12)
    np.testing.assert_allclose(G1, [400, 400], rtol=1e-12)
    np.testing.assert_allclose(G2, [30, 30], rtol=1e-12)


@pytest.mark.parametrize("poles, coeffs", [
    ((-2, -2 + 2j, -2 - 2j), [1, 6, 16, 16]),          # MODEL.md (3.11)
    ((-1, -1 + 1j, -1 - 1j), [1, 3, 4, 2]),            # "slow"
    ((-4, -4 + 4j, -4 - 4j), [1, 12, 64, 128]),        # "fast"
])
def test_characteristic_polynomials(poles, coeffs):
    """(s - p)(s^2 - 2 Re(p) s + |p|^2) expanded by hand."""
    np.testing.assert_allclose(characteristic(poles), coeffs, rtol=1e-12)


@pytest.mark.parametrize("bad", [(-1, -2 + 1j, -2 - 2j), (1, -2 + 2j, -2 - 2j), (-1, -2)])
def test_characteristic_rejects_bad_poles(bad):
    """Not conjugate-closed, unstable, or not three poles: ValueError."""
    with pytest.raises(ValueError):
        characteristic(bad)


def test_adaptive_lyapunov_closed_form():
    """P of (5.10) for A = [[0, I], [-a I, -b I]] per joint, solved by hand:
    p12 = 1/(2a), p22 = (1 + 1/a)/(2b), p11 = a p22 + b p12 (a = omega_n^2, b = 2 zeta omega_n)."""
    d = AdaptiveDesign()
    a, b = d.omega_n**2, 2 * d.zeta * d.omega_n
    p12 = 1 / (2 * a)
    p22 = (1 + 1 / a) / (2 * b)
    p11 = a * p22 + b * p12
    I = np.eye(2)
    np.testing.assert_allclose(d.P, np.block([[p11 * I, p12 * I], [p12 * I, p22 * I]]),
                               rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------- inversion terms

@pytest.mark.parametrize("seed", range(3))
def test_inversion_terms_from_mass_matrix(model2, seed):
    """theta'' = c2 + D2 u (3.5): D2 = (D^-1)[theta, theta] B1, c2 = -(D^-1 (h + dV/dz))[theta];
    c2_simplified (4.8) leaves h (Coriolis/centrifugal) out.  Random states, rel 1e-9."""
    from flexarm_testutils import random_params, random_state
    rng = np.random.default_rng(100 + seed)
    p = random_params(rng)
    z, zd = random_state(rng, 2)
    D = model2.mass_matrix(z, p)
    Di = np.linalg.inv(D)
    c2, D2, c2s = model2.compiled("inversion_terms")(z, zd, p.as_vector())
    h, gV = model2.h(z, zd, p), model2.grad_V(z, p)
    np.testing.assert_allclose(D2, Di[:2, :2], rtol=1e-9)
    np.testing.assert_allclose(c2[:, 0], -(Di @ (h + gV))[:2], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(c2s[:, 0], -(Di @ gV)[:2], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------- chapter 3 stabiliser

def test_open_loop_elastic_eigenvalues_are_locked_frequencies(model2, nominal, design_3b):
    """eig(A_tilde) at z* = S_theta (tracking poles, exact inversion) and +-j * the locked-joint
    frequencies sqrt(eig(D22^-1 K_q)) (the zero dynamics with theta held).  rel 1e-8."""
    z_star, _ = model2.equilibrium(THETA_STAR, nominal)
    np.testing.assert_allclose(design_3b.z_star, z_star, rtol=0, atol=1e-14)
    w = model2.locked_frequencies(z_star, nominal)
    want = np.concatenate([s_theta(), 1j * w, -1j * w])
    assert multiset_distance(design_3b.open_loop_poles, want) < 1e-8
    # PARAMETERS.md's figures for this arm: 13.0, 28.5, 113.6, 236.3 rad/s
    np.testing.assert_allclose(w, [13.0, 28.5, 113.6, 236.3], atol=0.06)


def test_case_3b_placement(design_3b):
    """3B: S_theta kept, elastic eigenvalues shifted by -2 -> requested = S_theta + (S_e - 2),
    and eig(A_tilde - B_tilde F) equals it (multiset, rel 1e-6).  The elastic closed-loop
    poles keep the open loop's imaginary parts."""
    d = design_3b
    ol = d.open_loop_poles
    elastic_ol = ol[np.abs(ol.real) < 1e-6]          # the undamped elastic set S_e
    assert len(elastic_ol) == 8
    want = np.concatenate([s_theta(), elastic_ol.imag * 1j - 2.0])
    assert multiset_distance(d.requested, want) < 1e-12
    cl = d.closed_loop_poles
    assert multiset_distance(cl, want) < POLE_TOL
    assert pole_mismatch(cl, want) < POLE_TOL          # the library's own metric agrees
    cl_elastic = cl[np.abs(cl.real + 2.0) < 1e-4]
    np.testing.assert_allclose(np.sort(cl_elastic.imag), np.sort(elastic_ol.imag), rtol=1e-7)
    assert np.all(cl.real < 0)


def test_case_3e_placement(model2, nominal):
    """3E's explicit elastic set -2 +- 20j, 53j, 233j, 318j (from cases.toml, as the thesis)."""
    case = get_case("3E")
    explicit = [-2 + 20j, -2 - 20j, -2 + 53j, -2 - 53j, -2 + 233j, -2 - 233j, -2 + 318j, -2 - 318j]
    assert multiset_distance(case.elastic_poles, explicit) == 0
    d = design_inverse_stabiliser(model2, nominal, THETA_STAR, tracking_gains(TRACKING_POLES),
                                  elastic_poles=case.elastic_poles)
    want = np.concatenate([s_theta(), explicit])
    assert multiset_distance(d.closed_loop_poles, want) < POLE_TOL
    with pytest.raises(ValueError):
        design_inverse_stabiliser(model2, nominal, THETA_STAR, tracking_gains(TRACKING_POLES),
                                  elastic_poles=explicit[:6])


def test_pole_mismatch_is_a_multiset_distance():
    """Order does not matter; a missing double pole is seen; shapes must agree."""
    a = np.array([-1, -1, -2 + 1j, -2 - 1j], complex)
    assert pole_mismatch(a[::-1], a) == 0
    assert pole_mismatch(np.array([-1, -3, -2 + 1j, -2 - 1j]), a) == pytest.approx(2.0)
    assert pole_mismatch(a[:3], a) == np.inf


def test_payload_cases_keep_nominal_design():
    """MODEL.md: 3D's stabiliser (A, B, F, z*) is the nominal arm's, i.e. equal to 3B's."""
    r3b, r3d = simulate("3B", t_end=0.05), simulate("3D", t_end=0.05)
    np.testing.assert_array_equal(r3d.stabiliser.F, r3b.stabiliser.F)
    np.testing.assert_array_equal(r3d.stabiliser.z_star, r3b.stabiliser.z_star)
    assert r3d.plant.m_p == 4.5 and r3d.plant.J_p == 1.125
    assert r3d.design_params == ArmParams.nominal()


# ---------------------------------------------------------------- chapter 5 stabiliser

def test_chapter5_placement(model2, nominal):
    """(5.22)-(5.23): every open-loop eigenvalue lambda of the linearised plant (+ servo) is asked
    to go to -|Re lambda| - 2 + j Im lambda, and eig(A - B F) is that set (rel 1e-6)."""
    d = design_plant_stabiliser(model2, nominal, THETA_STAR, shift_rigid=2.0, shift_elastic=2.0,
                                method="place")
    ol = d.open_loop_poles
    want = -np.abs(ol.real) - 2.0 + 1j * ol.imag
    assert multiset_distance(d.requested, want) < 1e-9
    np.testing.assert_allclose(np.sort(d.requested.imag), np.sort(ol.imag), atol=1e-9)
    assert multiset_distance(d.closed_loop_poles, want) < POLE_TOL
    # PARAMETERS.md: free-plant elastic modes near 73, 158, 1009, 1396 rad/s; gains ~5e4
    w = np.sort(np.abs(ol.imag[ol.imag > 1]))
    np.testing.assert_allclose(w, [73, 158, 1009, 1396], rtol=0.01)
    assert 3e4 < d.gain_norm < 8e4


def test_chapter5_lqr_fallback_is_stable(model2, nominal):
    """method="lqr": closed loop strictly stable; unknown methods are refused."""
    d = design_plant_stabiliser(model2, nominal, THETA_STAR, method="lqr")
    assert np.max(d.closed_loop_poles.real) < -1e-3
    with pytest.raises(ValueError):
        design_plant_stabiliser(model2, nominal, THETA_STAR, method="magic")


def test_stabiliser_designed_once_per_case(monkeypatch):
    """F is computed once per case, not per integration step: spy on design_inverse_stabiliser
    (the name simulate looks up) during a full 10 s run of 3B (~12 000 grid steps, a switch
    and thousands of CVODES steps): exactly one call; a second run of 3B reuses it."""
    calls = []
    real = stabilizer_mod.design_inverse_stabiliser

    def spy(*args, **kw):
        calls.append((args, kw))
        return real(*args, **kw)

    monkeypatch.setattr(stabilizer_mod, "design_inverse_stabiliser", spy)
    if hasattr(simulate_mod, "design_inverse_stabiliser"):
        monkeypatch.setattr(simulate_mod, "design_inverse_stabiliser", spy)
    simulate_mod._inverse_design.cache_clear()
    try:
        r = simulate("3B")
        assert r.metrics["t_switch"] is not None
        assert len(calls) == 1
        simulate("3B", t_end=0.1)
        assert len(calls) == 1
    finally:
        simulate_mod._inverse_design.cache_clear()


# ---------------------------------------------------------------- command generator

def command_closed_form(t, theta_star=THETA_STAR):
    """Step response of 16 / ((s + 2)(s^2 + 4 s + 8)) by partial fractions:
    s(t) = 1 - 2 e^-2t + e^-2t (cos 2t - sin 2t),  s' = 4 e^-2t (1 - cos 2t),
    s'' = -8 e^-2t (1 - cos 2t) + 8 e^-2t sin 2t.  Returns theta_c, theta_c', theta_c'' (N, 2)."""
    t = np.asarray(t, float)[:, None]
    e, c, s = np.exp(-2 * t), np.cos(2 * t), np.sin(2 * t)
    st = 1 - 2 * e + e * (c - s)
    sd = 4 * e * (1 - c)
    sdd = -8 * e * (1 - c) + 8 * e * s
    return theta_star * st, theta_star * sd, theta_star * sdd


def test_command_closed_form_matches_scipy():
    """The closed form above against scipy.signal.step/impulse (abs 1e-10 on a 1e-4 grid)."""
    t = np.arange(0, 6, 1e-4)
    sys = signal.lti([16.0], [1.0, 6.0, 16.0, 16.0])
    _, y = signal.step(sys, T=t)
    _, yd = signal.impulse(sys, T=t)
    th, thd, _ = command_closed_form(t, np.ones(2))
    np.testing.assert_allclose(th[:, 0], y, atol=1e-10)
    np.testing.assert_allclose(thd[:, 0], yd, atol=1e-10)


# ---------------------------------------------------------------- independent closed loop

@pytest.fixture(scope="module")
def reference_3b_phase1(model2, nominal):
    """Case 3B's first phase (stabiliser open) re-implemented in NumPy, integrated by SciPy:
    state (z, zd, w), w' = theta - theta_c (3.8); the command in closed form; the law
    u = D2^-1 (-c2 - G2 e' - G1 e - G0 w + theta_c'') (3.7) from the compiled inversion_terms,
    the plant from the compiled forward_dynamics.  DOP853, rtol = atol = 1e-12, to t = 2 s."""
    pv = nominal.as_vector()
    fd = model2.compiled("forward_dynamics")
    inv = model2.compiled("inversion_terms")
    k = model2.k
    G0, G1, G2 = 2000.0, 400.0, 30.0

    def rhs(t, x):
        z, zd, w = x[:k], x[k:2 * k], x[2 * k:]
        th, thd, thdd = (a[0] for a in command_closed_form([t]))
        c2, D2, _ = inv(z, zd, pv)
        e, ed = z[:2] - th, zd[:2] - thd
        u = np.linalg.solve(D2, -c2[:, 0] - G2 * ed - G1 * e - G0 * w + thdd)
        zdd = fd(z, zd, u, pv)[0][:, 0]
        return np.concatenate([zd, zdd, e])

    sol = solve_ivp(rhs, (0.0, 2.0), np.zeros(2 * k + 2), method="DOP853", rtol=1e-12,
                    atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def run_3b():
    return simulate("3B")


def test_closed_loop_matches_independent_integration(model2, reference_3b_phase1, run_3b):
    """simulate('3B') at t = 2.0 s (before the switch at 2.37 s) against the SciPy reference.

    Measured: z agrees to ~5e-10 relative to max |z| and zd to ~8e-7 relative (|zd| norms) with
    CVODES Adams at the library's rtol = atol = 1e-10 (BDF before commit 740b5bd: 2e-9 and 5e-6).
    The zd residual is the integrator's global error on the 113 and 236 rad/s modes (the
    library's loop at 1e-12 agrees ~100x better, next test); a wiring error (sign, gain, wrong
    term) would show as an O(1) difference.  Tolerances: z 1e-7, zd 1e-5 relative."""
    k = model2.k
    tr = run_3b.trajectory
    i = int(np.argmin(np.abs(tr.t - 2.0)))
    assert abs(tr.t[i] - 2.0) < 1e-12 and not tr.stabiliser[i]
    z_ref, zd_ref = reference_3b_phase1[:k], reference_3b_phase1[k:2 * k]
    assert np.max(np.abs(tr.z[i] - z_ref)) / np.max(np.abs(z_ref)) < 1e-7
    assert np.linalg.norm(tr.zd[i] - zd_ref) / np.linalg.norm(zd_ref) < 1e-5
    # the command the loop integrated is the closed form (3.11): abs 1e-8 rad (measured 1.2e-9,
    # CVODES at atol 1e-10) over [0, 2.3] s
    s = tr.t <= 2.3
    th, thd, _ = command_closed_form(tr.t[s])
    np.testing.assert_allclose(tr.theta_c[s], th, rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr.theta_c_d[s], thd, rtol=0, atol=1e-8)


def test_closed_loop_converges_to_reference_with_tolerance(model2, nominal, reference_3b_phase1):
    """The library's CasADi loop itself, integrated at rtol = atol = 1e-12 instead of 1e-10,
    agrees with the reference to 1e-9 in z and 1e-7 rad/s in zd (measured 2e-11 and 2e-9; w to
    1e-12): the difference of the previous test is integration tolerance, not the loop."""
    import dataclasses
    from flexarm_runtime.integrate import run_continuous
    from flexarm_runtime.loops import inverse_loop
    k = model2.k
    d = simulate_mod._inverse_design(model2, nominal, 2.0, None)
    spec = inverse_loop(model2, tuple(get_case("3B").command_poles), False)
    G0, G1, G2 = tracking_gains(TRACKING_POLES)
    pv = nominal.as_vector()
    P = spec.params.pack(p_plant=pv, p_inv=pv, theta_star=THETA_STAR, G0=G0, G1=G1, G2=G2,
                         F=d.F, q_star=d.z_star[2:], s=0.0)
    loop = dataclasses.replace(spec.loop, rtol=1e-12, atol=1e-12, _cache={})
    seg = run_continuous(loop, np.zeros(spec.state.size), P, 0.0, 2.0, 1e-3, use_event=False)
    x = seg.X[-1]
    assert seg.t[-1] == pytest.approx(2.0, abs=1e-12)
    ref = reference_3b_phase1
    assert np.max(np.abs(x[:k] - ref[:k])) < 1e-9
    assert np.max(np.abs(x[k:2 * k] - ref[k:2 * k])) < 1e-7
    np.testing.assert_allclose(spec.state.unpack(x, "w"), ref[2 * k:], rtol=0, atol=1e-12)
