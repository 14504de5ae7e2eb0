"""The thesis's cases run by id: chapter 3 (inverse law + switched stabiliser), chapter 4
(simplified law), the inversion-model option, and chapter 5 (sampled adaptive law + stabiliser).

Independent references: the command generator's analytic step response (exact tracking before the
switch), the static equilibrium, and convergence in the sample rate.  Where the thesis's numbers
cannot be met by this arm (PARAMETERS.md), the tests pin what the code finds and say so.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, signal

from flexarm_runtime import ArmParams
from flexarm_runtime.command import ReferenceModel
from flexarm_runtime.controllers import AdaptiveDesign
from flexarm_runtime.sampled import adaptive_loop, run_adaptive
from flexarm_runtime.simulate import THETA_STAR, simulate

_RUNS: dict = {}


def run(case, **kw):
    """simulate(case, **kw), memoised for this module (runs are deterministic)."""
    key = (case, tuple(sorted(kw.items())))
    if key not in _RUNS:
        _RUNS[key] = simulate(case, **kw)
    return _RUNS[key]


def static_state(model, p):
    z_star, _ = model.equilibrium(THETA_STAR, p)
    return z_star, model.tip_deflection(z_star, p)


def window_max(tr, values, t0, t1):
    s = (tr.t >= t0) & (tr.t <= t1)
    assert s.sum() > 10, (t0, t1)
    return np.max(np.abs(values[s]), axis=0)


# Command generator (3.11), poles -2, -2 +- 2j: 16 / ((s + 2)(s^2 + 4 s + 8)), by partial fractions
def step_closed_form(t):
    e = np.exp(-2 * t)
    return 1 - 2 * e + e * (np.cos(2 * t) - np.sin(2 * t))


def step_rate_closed_form(t):
    return 4 * np.exp(-2 * t) * (1 - np.cos(2 * t))


# ---------------------------------------------------------------- chapter 3

def test_3a_exact_tracking_and_peak_rates():
    """3A (stabiliser open): theta = theta_c at every sample (|error| < 1e-6 rad; the inversion is
    exact), thd_m within 0.5 % of the thesis's (74.8, 49.9) deg/s, and equal (rel 1e-3) to
    theta*_i * max of the command's impulse response computed by scipy.signal on a 1e-5 s grid
    (closed form: 4 e^(-pi/2) theta*_i at t = pi/4)."""
    r = run("3A")
    tr, m = r.trajectory, r.metrics
    assert m["outcome"] == "ok" and m["t_switch"] is None and m["t_settle"] is None
    assert not tr.stabiliser.any()
    assert np.max(np.abs(tr.z[:, :2] - tr.theta_c)) < 1e-6
    np.testing.assert_allclose(m["thd_m"], [74.8, 49.9], rtol=5e-3)
    t = np.arange(0.0, 3.0, 1e-5)      # the peak is at pi/4 s
    _, yd = signal.impulse(signal.lti([16.0], [1.0, 6.0, 16.0, 16.0]), T=t)
    want = np.degrees(THETA_STAR) * yd.max()
    np.testing.assert_allclose(m["thd_m"], want, rtol=1e-3)
    np.testing.assert_allclose(want, np.degrees(THETA_STAR) * 4 * np.exp(-np.pi / 2), rtol=1e-6)


def test_3a_elastic_modes_keep_oscillating(model2, nominal):
    """Thesis: in 3A the elastic modes oscillate undamped.  With the command at rest (t > 4 s),
    the tip's oscillation about its static value neither dies nor grows: amplitude over
    [8, 10] s within a factor 2 of that over [4, 6] s, and above 1 mm."""
    tr = run("3A").trajectory
    _, tip_star = static_state(model2, nominal)
    a_early = window_max(tr, tr.tip - tip_star, 4.0, 6.0)
    a_late = window_max(tr, tr.tip - tip_star, 8.0, 10.0)
    assert np.all(a_late > 1e-3)
    assert np.all((a_late / a_early > 0.5) & (a_late / a_early < 2.0))


def first_entry_time_of_command():
    """First t where the COMMAND is inside N_s: |theta_c - theta*| <= 5 deg and
    |theta_c'| <= 3 deg/s for both joints, from the closed-form step response (checked against
    scipy.signal.step) on a 1e-5 s grid, refined by brentq to 1e-12 s."""
    alpha, beta = np.radians(5.0), np.radians(3.0)

    def g(t):
        t = np.atleast_1d(t)
        d = np.vstack([np.abs(THETA_STAR[:, None] * (1 - step_closed_form(t))) / alpha,
                       np.abs(THETA_STAR[:, None] * step_rate_closed_form(t)) / beta])
        return d.max(axis=0) - 1

    t = np.arange(0.0, 6.0, 1e-5)
    _, y = signal.step(signal.lti([16.0], [1.0, 6.0, 16.0, 16.0]), T=t)
    np.testing.assert_allclose(step_closed_form(t), y, atol=1e-10)
    i = int(np.flatnonzero(g(t) <= 0)[0])
    return optimize.brentq(lambda x: g(x)[0], t[i - 1], t[i], xtol=1e-12)


def test_3b_switch_time():
    """t_switch = 2.38 +- 0.05 s (thesis) and, since tracking is exact before the switch, equal
    to within 1e-3 s to the first time the command enters N_s (independent: 2.374795 s).
    The stabiliser flag is off before and on after."""
    r = run("3B")
    ts = r.metrics["t_switch"]
    assert ts == pytest.approx(2.38, abs=0.05)
    assert ts == pytest.approx(first_entry_time_of_command(), abs=1e-3)
    tr = r.trajectory
    assert tr.t_switch == pytest.approx(ts, rel=1e-5)   # metrics round to 6 digits
    assert not tr.stabiliser[tr.t < tr.t_switch].any()
    assert tr.stabiliser[tr.t > tr.t_switch].all()
    # tracking is exact up to the switch
    pre = tr.t <= tr.t_switch
    assert np.max(np.abs(tr.z[pre, :2] - tr.theta_c[pre])) < 1e-6


def test_3b_captures_the_equilibrium(model2, nominal):
    """3B ends at (theta*, q*) of m.equilibrium (theta within 1e-3 deg, q within 1e-6, rates
    below 1e-5), settles (t_settle < 10 s), and the elastic oscillation decays: max |tip - tip*|
    over the last 2 s < 1/100 of that over the 2 s after the switch."""
    r = run("3B")
    tr, m = r.trajectory, r.metrics
    z_star, tip_star = static_state(model2, nominal)
    assert m["outcome"] == "ok"
    np.testing.assert_allclose(np.degrees(tr.z[-1, :2]), np.degrees(z_star[:2]), rtol=0, atol=1e-3)
    np.testing.assert_allclose(tr.z[-1, 2:], z_star[2:], rtol=0, atol=1e-6)
    assert np.max(np.abs(tr.zd[-1])) < 1e-5
    assert m["t_settle"] is not None and m["t_switch"] < m["t_settle"] < 10.0
    ts = m["t_switch"]
    after = window_max(tr, tr.tip - tip_star, ts, ts + 2.0)
    last = window_max(tr, tr.tip - tip_star, tr.t[-1] - 2.0, tr.t[-1])
    assert np.all(last < after / 100)


@pytest.mark.parametrize("cid", ["3C", "3D", "3E", "3F"])
def test_other_chapter3_cases_captured(cid):
    """3C, 3D, 3E, 3F: outcome ok and captured (t_settle not None, after the switch)."""
    m = run(cid).metrics
    assert m["outcome"] == "ok"
    assert m["t_switch"] is not None
    assert m["t_settle"] is not None and m["t_settle"] >= m["t_switch"]


def test_payload_trend_3c_3b_3d():
    """The thesis's trend: lighter payload (3C) -> smaller peak torques and tip deflections than
    3B, heavier (3D) -> larger, on both joints.  The command, hence thd_m, is the same."""
    b, c, d = (run(x).metrics for x in ("3B", "3C", "3D"))
    for key in ("u_m", "ue_m"):
        assert np.all(np.array(c[key]) < np.array(b[key])), key
        assert np.all(np.array(d[key]) > np.array(b[key])), key
    np.testing.assert_allclose(c["thd_m"], b["thd_m"], rtol=1e-4)
    np.testing.assert_allclose(d["thd_m"], b["thd_m"], rtol=1e-4)


def test_3f_slow_command_halves_rates():
    """Poles -1, -1 +- j are 3B's halved: time stretches by 2, rates halve (rel 1e-4), and
    the switch comes later than 3B's."""
    f, b = run("3F").metrics, run("3B").metrics
    np.testing.assert_allclose(f["thd_m"], np.array(b["thd_m"]) / 2, rtol=1e-4)
    assert f["t_switch"] > b["t_switch"]


# ---------------------------------------------------------------- chapter 4

@pytest.mark.parametrize("cid", ["4A", "4C"])
def test_simplified_law_diverges_complete_captures(cid):
    """Pinned finding (PARAMETERS.md's independent implementation saw the same): on this arm the
    simplified law (4.8) lets the undamped elastic modes grow and the run is unbounded before
    2 s (measured 0.83 s / 0.81 s), never switching; the complete law on the same case is ok
    and captured."""
    r = run(cid)
    m = r.metrics
    assert m["outcome"] == "unbounded"
    assert m["t_unbounded"] is not None and m["t_unbounded"] < 2.0
    assert m["t_settle"] is None
    c = r.complete
    assert c is not None and c.case.controller == "inverse"
    assert c.metrics["outcome"] == "ok" and c.metrics["t_settle"] is not None
    assert r.summary()["complete"]["outcome"] == "ok"


def test_4a_complete_run_is_3b():
    """4A's comparison run (complete law, nominal arm, same command) is case 3B: same figures."""
    c, b = run("4A").complete.metrics, run("3B").metrics
    for key in ("thd_m", "u_m", "ue_m", "the_m"):
        np.testing.assert_allclose(c[key], b[key], rtol=1e-9)
    assert c["t_switch"] == b["t_switch"] and c["t_settle"] == b["t_settle"]


def test_4c_complete_fast_command_doubles_rates():
    """4C's command poles -4, -4 +- 4j are 3B's doubled: with exact tracking thd_m doubles."""
    np.testing.assert_allclose(run("4C").complete.metrics["thd_m"],
                               2 * np.array(run("3B").metrics["thd_m"]), rtol=1e-4)


# ---------------------------------------------------------------- inversion model

def test_nominal_inversion_3d_not_captured(model2):
    """inversion_model="nominal" on 3D (plant 4.5 kg, inversion 4 kg): the model error turns into
    non-conservative coupling and the elastic oscillation GROWS while tracking: the tip's peak
    |w_i(L_i)| per 0.5 s window rises monotonically over [0, 2.5] s, by more than 5x (measured
    ~8x and ~14x), although the command is almost at rest after 2 s.  The run then enters N_s
    (2.72 s) but is not captured within 10 s: t_settle None, joint error > 0.5 deg and tip
    oscillation (peak-to-peak) > 1 cm in the last second.  With "plant" the same case settles,
    its tip peak stays below 6 cm and the last second is quiet (< 0.1 mm)."""
    nom, ok = run("3D", inversion_model="nominal"), run("3D")
    assert ok.metrics["t_settle"] is not None
    assert nom.metrics["t_settle"] is None
    assert nom.summary()["inversion_model"] == "nominal"
    tr = nom.trajectory
    peaks = np.array([window_max(tr, tr.tip, a, a + 0.5) for a in np.arange(0.0, 2.5, 0.5)])
    assert np.all(np.diff(peaks, axis=0) > 0), peaks
    assert np.all(peaks[-1] > 5 * peaks[0]), peaks
    assert np.all(window_max(ok.trajectory, ok.trajectory.tip, 0.0, 10.0) < 0.06)
    last = tr.t >= tr.t[-1] - 1.0
    assert np.max(np.abs(np.degrees(tr.z[last, :2] - THETA_STAR))) > 0.5
    assert np.all(np.ptp(tr.tip[last], axis=0) > 0.01)
    last_ok = ok.trajectory.t >= ok.trajectory.t[-1] - 1.0
    assert np.all(np.ptp(ok.trajectory.tip[last_ok], axis=0) < 1e-4)


def test_nominal_inversion_flutters_without_stabiliser():
    """The growth is an instability, not a forced transient: with the stabiliser open (3A's
    structure) and the 4.5 kg plant, the nominal-model inversion runs unbounded at ~3.1 s, while
    the command is nearly at rest (|theta_c'| < 2 deg/s, under 3 % of its peak, from 2.5 s on);
    the plant-model inversion of the same arm stays bounded and tracks exactly."""
    heavy = ArmParams.nominal().replace(m_p=4.5, J_p=1.125)
    bad = run("3A", plant=heavy, inversion_model="nominal", t_end=5.0)
    good = run("3A", plant=heavy, t_end=5.0)
    assert bad.metrics["outcome"] == "unbounded"
    assert 2.5 < bad.metrics["t_unbounded"] < 5.0
    tr = bad.trajectory
    rest = tr.t >= 2.5
    assert np.max(np.abs(np.degrees(tr.theta_c_d[rest]))) < 2.0
    assert good.metrics["outcome"] == "ok"
    assert np.max(np.abs(good.trajectory.z[:, :2] - good.trajectory.theta_c)) < 1e-6


# ---------------------------------------------------------------- chapter 5

def test_5a0_stabiliser_alone_unbounded():
    """5A0 (thesis): the stabiliser (5.23) alone from t = 0 does not bring the arm from rest at
    theta = 0 to theta*: unbounded (measured at 0.13 s)."""
    m = run("5A0").metrics
    assert m["outcome"] == "unbounded" and m["t_settle"] is None
    assert m["t_switch"] == 0.0


def test_5a_adaptive_then_stabiliser():
    """5A to t = 8 s (default sample rate 1 MHz): ok, t_switch == 3.0, the tracking error at
    t = 3 s below 10 deg (measured 3.7 deg), theta ends within 0.5 deg of theta*."""
    r = run("5A", t_end=8.0)
    tr, m = r.trajectory, r.metrics
    assert m["outcome"] == "ok"
    assert m["t_switch"] == 3.0
    assert r.summary()["sample_rate_hz"] == 1e6
    i = int(np.flatnonzero(np.isclose(tr.t, 3.0, atol=1e-9))[0])
    assert np.max(np.abs(np.degrees(tr.z[i, :2] - tr.theta_c[i]))) < 10.0
    np.testing.assert_allclose(np.degrees(tr.z[-1, :2]), np.degrees(THETA_STAR), atol=0.5)
    assert not tr.stabiliser[tr.t < 3.0 - 1e-9].any() and tr.stabiliser[tr.t > 3.0].all()


def test_5a_reference_model_is_the_chapter3_command():
    """Chapter 5's theta_c (reference model 5.2 driven through 2/(s+2)) against (a) its exact
    transfer function 2 wn^2 / ((s+2)(s^2 + 2 zeta wn s + wn^2)) by scipy.signal.lsim (abs 1e-7
    rad) and (b) chapter 3's closed-form command (abs 1e-3 rad: zeta = 0.707 is not exactly
    1/sqrt(2), so wn^2 = 8.0024, not 8)."""
    d = ReferenceModel()
    tr = run("5A", t_end=8.0).trajectory
    t, keep = np.unique(tr.t, return_index=True)
    th = tr.theta_c[keep]
    sys = signal.lti([2 * d.omega_n**2], np.polymul([1, 2], [1, 2 * d.zeta * d.omega_n, d.omega_n**2]))
    _, y, _ = signal.lsim(sys, np.ones_like(t), t)
    np.testing.assert_allclose(th, THETA_STAR * y[:, None], rtol=0, atol=1e-7)
    np.testing.assert_allclose(th, THETA_STAR * step_closed_form(t)[:, None], rtol=0, atol=1e-3)


def adaptive_phase(model, rate, t_end):
    """Chapter 5's adaptive phase alone, set up as simulate._run_chapter5 does (nominal arm,
    rest at theta = 0, beta(0) = 200, eps(0) = 0.1); returns (outcome, t_stop, error (2,) at
    t_end in rad, max |u| (2,))."""
    p, ref, ad = ArmParams.nominal(), ReferenceModel(), AdaptiveDesign()
    k = model.k
    loop = adaptive_loop(model, ref, ad, 1.0 / rate)
    S = loop.state
    x0 = S.pack(z=np.zeros(k), zd=np.zeros(k), c=np.zeros(ref.size), beta=ad.beta0, eps=ad.eps0,
                u_max=np.zeros(2), thd_max=np.zeros(2), tip_max=np.zeros(2), err_max=np.zeros(2))
    P = loop.params.pack(p_plant=p.as_vector(), theta_star=THETA_STAR)
    t, X, outcome, t_stop = run_adaptive(loop, x0, P, t_end)
    last = X[-1]
    theta_c = np.array(loop.record(last, P)[1]).ravel()
    return outcome, t_stop, S.unpack(last, "z")[:2] - theta_c, S.unpack(last, "u_max")


@pytest.fixture(scope="module")
def adaptive_sweep(model2):
    return {rate: adaptive_phase(model2, rate, 0.5) for rate in (250e3, 500e3, 1e6, 2e6)}


def test_adaptive_sample_rate_convergence(adaptive_sweep):
    """The sampled adaptive law converges in the sample rate: the tracking error at t = 0.5 s
    and max |u| over [0, 0.5] s, at 250 kHz, 500 kHz, 1 MHz, 2 MHz: the successive differences
    shrink by a ratio < 0.75 per halving of the period (measured 0.24-0.55: first order, as a
    zero-order hold), so 1 MHz is within ~0.25 deg of the limit."""
    rates = sorted(adaptive_sweep)
    assert all(adaptive_sweep[r][0] == "end" for r in rates)
    err = np.array([adaptive_sweep[r][2] for r in rates])
    umax = np.array([adaptive_sweep[r][3] for r in rates])
    for series in (err, umax):
        diffs = np.abs(np.diff(series, axis=0))
        assert np.all(diffs[1:] < 0.75 * diffs[:-1]), diffs
    assert np.all(np.abs(np.degrees(err[-1] - err[-2])) < 0.25)


def test_adaptive_diverges_at_100khz(model2):
    """At 100 kHz the sampled law explodes within 0.1 s (measured at the first 1 ms record).

    Why: in its boundary layer the law is linear with velocity gain
    Pi^2 * 2 (B^T P)_22 / eps = 200^2 * 2 * 0.1406 / 0.1 ~ 1.1e5 N m s/rad, and D2 = the joint
    block of D^-1 has eigenvalues up to ~590 1/(kg m^2) at theta = 0 (the hub torque drives a light
    elastic link root), so the loop gain is ~6.6e7 1/s: a zero-order hold needs a period far
    below 1/(gain) to stay in the layer; above ~1 MHz the law chatters at the saturation with a
    per-sample kick ~ D2 Pi T, which at 10 us is large enough to throw the arm out.  The gain is
    recomputed here from the design and the mass matrix."""
    ad = AdaptiveDesign()
    Pi0 = ad.beta0[3]                      # regressor (|e|, |e'|, |e'|^2, 1) at zero error
    gain_v = Pi0**2 * 2 * ad.BtP[0, 2] / ad.eps0
    p = ArmParams.nominal()
    D2_max = np.max(np.linalg.eigvalsh(np.linalg.inv(model2.mass_matrix(np.zeros(model2.k), p))[:2, :2]))
    assert 5e7 < gain_v * D2_max < 8e7
    outcome, t_stop, _, _ = adaptive_phase(model2, 100e3, 0.1)
    assert outcome == "unbounded" and t_stop <= 0.1
