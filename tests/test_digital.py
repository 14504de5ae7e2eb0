"""The digital controller loop (flexarm_runtime.digital) against an independent sampled-data simulation.

The reference below is plain Python: a delay line of held torques, saturation,
the motor lag as an ODE state, and scipy's DOP853 over the compiled plant between
samples.  Only the control law itself (tested elsewhere) is shared.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexarm_runtime import ArmParams
from flexarm_runtime.cases import get_case
from flexarm_runtime.command import CommandGenerator, characteristic, tracking_gains
from flexarm_runtime.controllers import inverse_law
from flexarm_runtime.hardware import Hardware
from flexarm_runtime.model import load_model
from flexarm_runtime.simulate import THETA_STAR, TRACKING_POLES, simulate

RATE = 2000.0


def _reference(model, p, hw: Hardware, t_end: float):
    """Sampled-data inverse law (3A: no stabiliser) by hand: returns z at every sample."""
    k, T = model.k, 1.0 / hw.sample_rate
    G0, G1, G2 = tracking_gains(TRACKING_POLES)
    zs, zds, ths, thds, thdds, ws = (ca.SX.sym(n, m) for n, m in
                                     (("z", k), ("zd", k), ("th", 2), ("thd", 2), ("thdd", 2), ("w", 2)))
    law = ca.Function("law", [zs, zds, ths, thds, thdds, ws], [inverse_law(
        model.casadi_function("inversion_terms"), zs, zds, p.as_vector(), ths, thds, thdds, ws,
        G0, G1, G2)])
    _, a2, a1, a0 = characteristic(CommandGenerator().poles)
    lim = np.asarray(hw.torque_limit if hw.torque_limit else (np.inf, np.inf))
    m, frac = hw.delay_split
    tau = hw.motor_lag

    def rhs(_t, y, u_cmd):
        z, zd, c, ua = y[:k], y[k:2 * k], y[2 * k:2 * k + 6], y[2 * k + 6:]
        torque = u_cmd if tau == 0 else ua
        cd = np.concatenate([c[2:4], c[4:6], -a2 * c[4:6] - a1 * c[2:4] - a0 * (c[0:2] - THETA_STAR)])
        uad = np.zeros(2) if tau == 0 else (u_cmd - ua) / tau
        return np.concatenate([zd, model.forward_dynamics(z, zd, torque, p), cd, uad])

    y = np.zeros(2 * k + 8)
    w = np.zeros(2)
    history = [np.zeros(2)] * (m + 2)        # u[k-1], u[k-2], ... (zero before t = 0)
    out = [y[:k].copy()]
    for _ in range(int(round(t_end / T))):
        z, zd, c = y[:k], y[k:2 * k], y[2 * k:2 * k + 6]
        u = np.clip(np.array(law(z, zd, c[0:2], c[2:4], c[4:6], w)).ravel(), -lim, lim)
        history = [u] + history[:-1]
        pieces = [(frac * T, history[m + 1]), ((1 - frac) * T, history[m])] if frac else [(T, history[m])]
        w = w + T * (z[0:2] - c[0:2])
        for span, u_cmd in pieces:
            y = solve_ivp(rhs, (0, span), y, args=(u_cmd,), method="DOP853", rtol=1e-11,
                          atol=1e-12).y[:, -1]
        out.append(y[:k].copy())
    return np.array(out)


@pytest.mark.parametrize("hw", [
    Hardware(sample_rate=RATE),
    Hardware(sample_rate=RATE, delay=2.6 / RATE, motor_lag=3e-3, torque_limit=(0.5, 0.04)),
], ids=["zoh", "delay-lag-saturation"])
def test_digital_loop_matches_independent_sampled_simulation(hw):
    model = load_model(2)
    p = ArmParams.nominal()
    t_end = 0.1
    ref = _reference(model, p, hw, t_end)
    res = simulate(get_case("3A"), hardware=hw, t_end=t_end)
    got = res.trajectory.z
    # records are 1 ms apart = every 2nd sample at 2 kHz
    want = ref[::2][: len(got)]
    assert got.shape == want.shape
    scale = np.max(np.abs(want), axis=0) + 1e-9
    # the loop's plant steps are RK4 at h = 0.1 ms (fastest free mode 1396 rad/s: wh = 0.14),
    # measured 2.5e-6 of each coordinate's range; a sample of delay off would be ~1e-1
    assert np.max(np.abs(got - want) / scale) < 1e-5


def test_saturation_binds_and_the_lag_smooths_it():
    """The limits above really bind (else the second case would test nothing)."""
    sat = Hardware(sample_rate=RATE, delay=2.6 / RATE, torque_limit=(0.5, 0.04))
    u = simulate(get_case("3A"), hardware=sat, t_end=0.1).trajectory.u
    assert np.array_equal(np.max(np.abs(u), axis=0), [0.5, 0.04])
    free = simulate(get_case("3A"), hardware=Hardware(sample_rate=RATE), t_end=0.1)
    assert np.max(np.abs(free.trajectory.u[:, 0])) > 0.7
    lagged = Hardware(sample_rate=RATE, delay=2.6 / RATE, motor_lag=3e-3, torque_limit=(0.5, 0.04))
    u_lag = simulate(get_case("3A"), hardware=lagged, t_end=0.1).trajectory.u
    # a first-order lag approaches the saturated command but never exceeds it
    assert np.all(np.max(np.abs(u_lag), axis=0) < [0.5, 0.04])
    assert np.all(np.max(np.abs(u_lag), axis=0) > [0.49, 0.039])


def test_fast_sampling_converges_to_the_continuous_controller():
    """ZOH error shrinks with T towards the continuous-time 3A run (first order in T)."""
    cont = simulate("3A", t_end=1.0).trajectory.z
    errs = []
    for rate in (50_000.0, 100_000.0, 200_000.0):
        z = simulate("3A", t_end=1.0, hardware=Hardware(sample_rate=rate)).trajectory.z
        errs.append(np.max(np.abs(z[:, 2:] - cont[:, 2:])))
    # first order in T (measured ratios 2.1, 2.07); at 200 kHz still 6 % of the modal
    # range: the held inverse law excites the elastic modes strongly (docs/REPORT.md)
    assert errs[0] / errs[1] > 1.8 and errs[1] / errs[2] > 1.8
    assert errs[2] < 0.1 * np.max(np.abs(cont[:, 2:]))


def test_bad_hardware_is_refused_with_what_is_allowed():
    with pytest.raises(ValueError, match="torque_limit must be two positive"):
        Hardware(torque_limit=(10.0, -1.0))
    with pytest.raises(ValueError, match="delay must be between 0 and 64 sample periods"):
        Hardware(sample_rate=1000.0, delay=0.1)
    with pytest.raises(ValueError, match="whole multiple of 1000 Hz"):
        Hardware(sample_rate=1500.0)
    with pytest.raises(ValueError, match="need an observer"):
        from flexarm_runtime.sensors import Sensors
        Hardware(sensors=Sensors(noise_theta=1e-3))
    with pytest.raises(ValueError, match="motor_lag must be"):
        Hardware(motor_lag=float("nan"))


def test_chapter5_digital_loop_equals_the_sampled_adaptive_loop():
    """5A's adaptive phase: the digital loop at 1 MHz against sampled.py's own loop (same rule)."""
    from flexarm_runtime.simulate import _adaptive_phase
    model = load_model(2)
    t_end = 0.02
    ref_traj, _, _, _ = _adaptive_phase(model, ArmParams.nominal(), 1e6, t_end)
    got = simulate("5A", t_end=t_end, hardware=Hardware(sample_rate=1e6)).trajectory
    assert got.z.shape == ref_traj.z.shape
    assert np.max(np.abs(got.z - ref_traj.z)) < 1e-12
    # the law chatters sample to sample (its boundary layer), so compare the running peaks
    for key in ("u_m", "thd_m", "ue_m", "the_m"):
        assert np.allclose(got.peaks[key], ref_traj.peaks[key], rtol=1e-9), key


def test_chapter5_stabiliser_phase_converges_to_the_continuous_loop():
    """5A0 (u* - F dx from t = 0, |F| ~ 5e4) held at 1 and 2 MHz: first order in T."""
    cont = simulate("5A0", t_end=0.05).trajectory
    scale = np.max(np.abs(cont.z), axis=0) + 1e-12
    errs = [np.max(np.abs(simulate("5A0", t_end=0.05, hardware=Hardware(sample_rate=r)).trajectory.z
                          - cont.z) / scale) for r in (1e6, 2e6)]
    assert errs[0] < 0.03                      # measured 0.020
    assert 1.8 < errs[0] / errs[1] < 2.2       # measured 2.02


def test_chapter5_switch_is_reported_only_when_reached():
    short = simulate("5A", t_end=0.01, hardware=Hardware(sample_rate=1e6))
    assert short.metrics["t_switch"] is None
    assert not short.trajectory.stabiliser.any()
    cont = simulate("5A", t_end=0.01)                 # the continuous-time path alike
    assert cont.metrics["t_switch"] is None and cont.trajectory.t[-1] == pytest.approx(0.01)
    assert np.allclose(cont.trajectory.z, short.trajectory.z, atol=1e-12)
