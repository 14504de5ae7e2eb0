"""The figures of a run (INTERFACE.md) on synthetic trajectories with known answers.

t_settle: first time after which |theta - theta*| < 0.5 deg (both joints) and the tip deflections
stay within 1 mm of their final static values; None if never, or if the run is unbounded.
"""
from __future__ import annotations

import numpy as np
import pytest

from flexarm_runtime.metrics import Trajectory, compute_metrics

THETA_STAR = np.radians([90.0, 60.0])
TIP_STAR = np.array([-0.0311, -0.0072])
DT = 0.01


def synthetic(theta_err_deg, tip_dev_m, t=None, **kw) -> Trajectory:
    """theta = theta* + err, tip = tip* + dev; err (N, 2) in deg, dev (N, 2) in m."""
    if t is None:
        t = DT * np.arange(len(theta_err_deg))
    n = len(t)
    z = np.zeros((n, 6))
    z[:, :2] = THETA_STAR + np.radians(theta_err_deg)
    zd = np.zeros((n, 6))
    zd[:, :2] = np.gradient(z[:, :2], t, axis=0)
    return Trajectory(t=t, z=z, zd=zd, theta_c=np.tile(THETA_STAR, (n, 1)),
                      theta_c_d=np.zeros((n, 2)), u=np.zeros((n, 2)), tip=TIP_STAR + tip_dev_m,
                      stabiliser=np.ones(n, bool), **kw)


def test_t_settle_smooth_crossings():
    """theta1 error 2 deg e^-t crosses 0.5 deg at ln 4 = 1.386 s; tip2 deviation 3 mm e^(-t/5)
    crosses 1 mm at 5 ln 3 = 5.493 s: t_settle is the later, to one sample (0.01 s)."""
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    err = np.column_stack([2.0 * np.exp(-t), np.zeros_like(t)])
    dev = np.column_stack([np.zeros_like(t), 3e-3 * np.exp(-t / 5)])
    m = compute_metrics(synthetic(err, dev, t), THETA_STAR, TIP_STAR)
    assert 5 * np.log(3) <= m["t_settle"] <= 5 * np.log(3) + DT + 1e-9
    # the angle alone would settle at ln 4
    m2 = compute_metrics(synthetic(err, 0 * dev, t), THETA_STAR, TIP_STAR)
    assert np.log(4) <= m2["t_settle"] <= np.log(4) + DT + 1e-9


def test_t_settle_is_after_the_last_violation():
    """Inside the bands from 2 s, but a 0.6 deg spike on joint 2 at t = 3.00 s and a 1.2 mm tip
    excursion on link 1 at t = 4.50 s: t_settle = 4.51 s (the first sample after the last
    violation), not 2 s."""
    n = 1001
    err = np.full((n, 2), 0.4)
    err[:200] = 1.0
    err[300, 1] = 0.6
    dev = np.full((n, 2), 5e-4)
    dev[450, 0] = -1.2e-3
    m = compute_metrics(synthetic(err, dev), THETA_STAR, TIP_STAR)
    assert m["t_settle"] == pytest.approx(4.51, abs=1e-9)


def test_t_settle_none_if_it_never_settles_and_t0_if_always():
    n = 501
    err = np.full((n, 2), 0.1)
    dev = np.zeros((n, 2))
    assert compute_metrics(synthetic(err, dev), THETA_STAR, TIP_STAR)["t_settle"] == 0.0
    err[-1, 0] = 0.7                               # leaves the band at the very end
    assert compute_metrics(synthetic(err, dev), THETA_STAR, TIP_STAR)["t_settle"] is None
    err[-1, 0] = 0.1
    dev[-1, 1] = 2e-3                              # tip leaves the band at the very end
    assert compute_metrics(synthetic(err, dev), THETA_STAR, TIP_STAR)["t_settle"] is None


def test_unbounded_run_has_no_t_settle():
    """Even if its last samples sit in the bands, an unbounded run reports t_settle None."""
    n = 301
    tr = synthetic(np.zeros((n, 2)), np.zeros((n, 2)), outcome="unbounded", t_unbounded=3.0)
    m = compute_metrics(tr, THETA_STAR, TIP_STAR)
    assert m["outcome"] == "unbounded" and m["t_settle"] is None and m["t_unbounded"] == 3.0


def test_peak_figures_and_units():
    """thd_m deg/s = max |theta'|, u_m N m = max |u|, ue_m cm = 100 max |tip|, the_m deg =
    max |theta - theta_c|; `peaks` (measured between samples) raise them but never lower."""
    n = 101
    t = DT * np.arange(n)
    tr = synthetic(np.zeros((n, 2)), np.zeros((n, 2)), t)
    tr.zd[:, :2] = 0.0
    tr.zd[40, 0], tr.zd[60, 1] = -np.radians(75.0), np.radians(50.0)
    tr.u[10] = [-211.7, 83.7]
    tr.tip[:] = 0.0
    tr.tip[20] = [0.0508, -0.0249]
    tr.theta_c[30] = THETA_STAR - np.radians([0.29, -0.104])
    m = compute_metrics(tr, THETA_STAR, np.zeros(2))
    np.testing.assert_allclose(m["thd_m"], [75.0, 50.0], rtol=1e-6)
    np.testing.assert_allclose(m["u_m"], [211.7, 83.7], rtol=1e-6)
    np.testing.assert_allclose(m["ue_m"], [5.08, 2.49], rtol=1e-6)
    np.testing.assert_allclose(m["the_m"], [0.29, 0.104], rtol=1e-5)
    tr.peaks = {"u_m": np.array([300.0, 1.0]), "ue_m": np.array([0.06, 0.0])}
    m = compute_metrics(tr, THETA_STAR, np.zeros(2))
    np.testing.assert_allclose(m["u_m"], [300.0, 83.7], rtol=1e-6)
    np.testing.assert_allclose(m["ue_m"], [6.0, 2.49], rtol=1e-6)


def test_concatenate_keeps_order_and_peaks():
    a = synthetic(np.zeros((10, 2)), np.zeros((10, 2)))
    b = synthetic(np.zeros((5, 2)), np.zeros((5, 2)), t=0.1 + DT * np.arange(5))
    a.peaks = {"u_m": np.array([5.0, 1.0])}
    b.peaks = {"u_m": np.array([2.0, 7.0])}
    c = Trajectory.concatenate([a, b], t_switch=0.1)
    assert len(c.t) == 15 and np.all(np.diff(c.t) >= 0)
    np.testing.assert_array_equal(c.peaks["u_m"], [5.0, 7.0])
    assert c.t_switch == 0.1 and c.outcome == "ok"


def test_unbounded_chapter4_case_has_no_t_settle():
    """A real unbounded run (4A, simplified law): t_settle None, t_unbounded set."""
    from flexarm_runtime.simulate import simulate
    m = simulate("4A", compare=False).metrics
    assert m["outcome"] == "unbounded" and m["t_settle"] is None and m["t_unbounded"] > 0
