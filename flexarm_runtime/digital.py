"""Any case's controller as a digital controller on real actuators (:class:`.Hardware`).

One sample period T, as a CasADi SX function of the loop state, that sample's
sensor noise and the parameters:

1. measure ``y = C x`` plus noise, quantised (:mod:`.sensors`);
2. the laws read the exact state, or with an observer its estimate (all laws and
   the switch, or the stabiliser only: ``Hardware.observer_scope``);
3. the case's law (:func:`_inverse_law_step` for chapters 3-4 with the N_s
   switch, :func:`_chapter5_law_step` for the adaptive law then u* - F dx)
   gives the torque u[k] and updates its memory (servo integral by the
   sample-and-hold rule ``w += T (theta - theta_c)``);
4. u[k] enters a delay line; the motors receive u[k - m] (and, for a fractional
   delay f, u[k - m - 1] during the first f T of the period), saturated;
5. plant, command generator and motor lag advance over T by RK4 steps of at most
   :data:`~flexarm_runtime.sampled.MAX_SUBSTEP` (the lag in closed form);
6. the observer predicts with the nonlinear model under u[k] (it does not know
   the delay or the lag) and corrects with its gain (:mod:`.observer`).

Samples are rolled into compiled C (mapaccum) so no Python runs per sample;
running maxima of |u|, |theta'|, |tip| and |theta - theta_c| are in the state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .command import CommandGenerator, ReferenceModel
from .controllers import (AdaptiveDesign, adaptive_law, inverse_law, inverse_stabiliser_term,
                          plant_stabiliser_law)
from .hardware import MAX_DELAY_SAMPLES, record_interval
from .jit import compiled
from .loops import Layout, physical_bound, switch_box
from .model import Model
from .sampled import MAX_SUBSTEP, rk4_hold
from .sensors import N_OUTPUTS, measure

__all__ = ["DigitalLoop", "digital_loop", "run_digital", "RECORDS_PER_CALL"]

#: Records (1 ms each) advanced per call of the compiled loop.
RECORDS_PER_CALL = 50
#: Order of the Taylor series of expm(A T) in the EKF's Jacobian.
EKF_EXPM_ORDER = 6


@dataclass
class DigitalLoop:
    state: Layout
    params: Layout
    block: ca.Function      # (x, noise (4, per_record * R), P) -> states at R records
    record: ca.Function     # (x, P) -> (u applied, theta_c, theta_c_d, tip, bound,
    #                                  estimate error (theta_hat - theta, tip_hat - tip))
    sample_period: float
    per_record: int


def _switch_state(ps, xs, z, zd, family, T):
    """(stabiliser on at this sample, memory of the switch).

    The switch reads the joint encoders and rates (theta, theta'), never the estimate.
    """
    if family == "inverse":
        before = xs["s"] > 0.5
        inside = switch_box(z, zd, ps["theta_star"]) <= 0
        s_new = ca.if_else(before, 1, ca.if_else(inside, ps["may_switch"], 0))
        t_sw = ca.if_else(ca.logic_and(ca.logic_not(before), s_new > 0.5), xs["count"] * T, xs["t_sw"])
        return s_new > 0.5, {"s": s_new, "t_sw": t_sw}
    return xs["count"] >= ps["k_switch"], {}


def _inverse_law_step(model, ps, xs, ze, zde, c, cmd, T, simplified, on):
    """Chapters 3-4: torque and servo-integral update from the estimate."""
    th_c, th_c_d, th_c_dd = cmd.outputs(c, ps["theta_star"])
    F = ca.reshape(ps["F"], 2, 2 * model.k + 2)
    v = ca.if_else(on, inverse_stabiliser_term(F, ze, zde, ps["q_star"], th_c, th_c_d, xs["w"]), 0)
    u = inverse_law(model.casadi_function("inversion_terms"), ze, zde, ps["p_inv"], th_c,
                    th_c_d, th_c_dd, xs["w"], ps["G0"], ps["G1"], ps["G2"], v=v,
                    simplified=simplified)
    return u, {"w": xs["w"] + T * (ze[0:2] - th_c)}


def _chapter5_law_step(model, ps, xs, ze, zde, c, ref, T, design: AdaptiveDesign, on):
    """Chapter 5: adaptive law before sample ``k_switch``, then u* - F dx with its integral zs."""
    th_c, th_c_d, _ = ref.outputs(c, ps["theta_star"])
    adaptive = ca.logic_not(on)
    u_ad, beta_rate = adaptive_law(design, ze[0:2] - th_c, zde[0:2] - th_c_d, xs["beta"], xs["eps"])
    F = ca.reshape(ps["F"], 2, 2 * model.k + 2)
    u_st = plant_stabiliser_law(F, ps["u_star"], ze, zde, ps["q_star"], th_c, th_c_d, xs["zs"])
    u = ca.if_else(adaptive, u_ad, u_st)
    memory = {"beta": xs["beta"] + ca.if_else(adaptive, T * beta_rate, 0),
              "eps": ca.if_else(adaptive, xs["eps"] * math.exp(-design.n8 * T), xs["eps"]),
              "zs": xs["zs"] + ca.if_else(adaptive, 0, T * (ze[0:2] - th_c))}
    return u, memory


def _lag_decay(t_rel, tau):
    """exp(-t/tau) of the first-order motor lag (0: no lag, the command acts at once)."""
    return ca.if_else(tau > 0, ca.exp(-t_rel / ca.fmax(tau, 1e-300)), 0)


def _lagged_rhs(f_plant, y, p, u_cmd, ua0, tau, t_rel):
    """Plant RHS at t_rel into a substep whose motors start at ua0 and aim at u_cmd."""
    return f_plant(y, u_cmd + (ua0 - u_cmd) * _lag_decay(t_rel, tau), p)


def _advance(f_plant, y, ua, p, u_cmd, tau, span, n_sub):
    """Plant + lag over ``span`` (SX) with the motors commanded u_cmd: RK4, n_sub steps."""
    h = span / n_sub
    for _ in range(n_sub):
        ua0 = ua
        y = rk4_hold(lambda yy, tt: _lagged_rhs(f_plant, yy, p, u_cmd, ua0, tau, tt), y, h)
        ua = u_cmd + (ua0 - u_cmd) * _lag_decay(h, tau)
    return y, ua


def _ekf_gain(f_obs, xh, u, p, ps, xs, C, T, n):
    """Predictor-form EKF: gain K and next covariance from the Jacobian at (x_hat, u).

    Phi's Jacobian is expm(A T) by its Taylor series to :data:`EKF_EXPM_ORDER` (the
    spectral radius of A T is 0.014 at 100 kHz for this arm, but A is far from normal):
    K = F P C' (C P C' + R)^-1,  P+ = F P F' - K (C P C' + R) K' + Q.
    """
    xo, uo, po = ca.SX.sym("xo", n), ca.SX.sym("uo", 2), ca.SX.sym("po", p.shape[0])
    jac = ca.Function("observer_jac", [xo, uo, po], [ca.jacobian(f_obs(xo, uo, po), xo)])
    A = jac(xh, u, p)
    AT, I = A * T, ca.DM.eye(n)
    F = I
    for j in range(EKF_EXPM_ORDER, 0, -1):      # Horner: I + AT (I + AT/2 (I + ...))
        F = I + AT @ F / j
    P = ca.if_else(xs["ob"] > 0.5, ca.reshape(xs["cov"], n, n), ca.reshape(ps["P0"], n, n))
    S = C @ P @ C.T + ca.reshape(ps["Rk"], N_OUTPUTS, N_OUTPUTS)
    K = F @ P @ C.T @ ca.inv(S)
    P_next = F @ P @ F.T - K @ S @ K.T + ca.reshape(ps["Qk"], n, n)
    return K, ca.vec((P_next + P_next.T) / 2)


@lru_cache(maxsize=None)
def digital_loop(model: Model, family: str, sample_period: float, *, observer: bool,
                 split_delay: bool, command_poles: tuple = (), simplified: bool = False,
                 design: AdaptiveDesign = AdaptiveDesign(), ekf: bool = False) -> DigitalLoop:
    """Build the digital loop; ``family`` is ``"inverse"`` (chapters 3-4) or ``"chapter5"``.

    ``ekf``: the observer's gain is an extended Kalman filter's (covariance in the state).
    """
    k, T = model.k, sample_period
    _, per_record = record_interval(T)
    ref = CommandGenerator(poles=command_poles) if family == "inverse" else ReferenceModel()
    memory_layout = ({"w": 2, "s": 1, "t_sw": 1} if family == "inverse"
                     else {"beta": 4, "eps": 1, "zs": 2})
    nb = 2 * (MAX_DELAY_SAMPLES + 1)
    n_cov = (2 * k) ** 2 if (observer and ekf) else 0
    S = Layout(z=k, zd=k, c=ref.size, ua=2, xh=2 * k if observer else 0,
               ob=1 if observer else 0, cov=n_cov, **memory_layout, buf=nb, count=1,
               u_max=2, thd_max=2, tip_max=2, err_max=2)
    law_params = (dict(G0=2, G1=2, G2=2, may_switch=1) if family == "inverse"
                  else dict(k_switch=1, u_star=2))
    PL = Layout(p_plant=12, p_inv=12, theta_star=2, F=2 * (2 * k + 2), q_star=k - 2, **law_params,
                L=2 * k * N_OUTPUTS, C=N_OUTPUTS * 2 * k, sigma=N_OUTPUTS, steps=N_OUTPUTS,
                Qk=n_cov, Rk=N_OUTPUTS**2 if n_cov else 0, P0=n_cov,
                u_lim=2, tau=1, obs_box=1, obs_all=1, q_init=k - 2,
                sel_now=MAX_DELAY_SAMPLES + 1, sel_old=MAX_DELAY_SAMPLES + 1, frac=1)
    x, xs = S.sym("x")
    p, ps = PL.sym("P")
    noise = ca.SX.sym("noise", N_OUTPUTS)
    z, zd, c = xs["z"], xs["zd"], xs["c"]
    fd = model.casadi_function("forward_dynamics")
    C = ca.reshape(ps["C"], N_OUTPUTS, 2 * k)
    y = C @ ca.vertcat(z, zd) + ps["sigma"] * noise
    y = ca.if_else(ps["steps"] > 0, ca.floor(y / ca.fmax(ps["steps"], 1e-300) + 0.5) * ps["steps"], y)
    x_exact = ca.vertcat(z, zd)
    if observer:
        # The estimate starts once the encoders read both joints within obs_box of theta*
        # (default: at t = 0) from those readings, a static deflection q_init and rest.  With
        # obs_all every law and the switch read it (measured variables only); otherwise only
        # the stabiliser does.  (With slow rigid error poles a z*-designed gain is unstable
        # 2 deg from theta*: docs/REPORT.md.)
        near = ca.mmax(ca.fabs(y[0:2] - ps["theta_star"])) <= ps["obs_box"]
        ob_new = ca.if_else(ca.logic_or(xs["ob"] > 0.5, near), 1, 0)
        x_init = ca.vertcat(y[0:2], ps["q_init"], ca.SX.zeros(k))
        xh_use = ca.if_else(xs["ob"] > 0.5, xs["xh"], x_init)
        read_all = ca.logic_and(ps["obs_all"] > 0.5, ob_new > 0.5)
        x_sw = ca.if_else(read_all, xh_use, x_exact)
        on, mem = _switch_state(ps, xs, x_sw[:k], x_sw[k:], family, T)
        xe = ca.if_else(ca.logic_or(read_all, on), xh_use, x_exact)
    else:
        on, mem = _switch_state(ps, xs, z, zd, family, T)
        xe = x_exact
    ze, zde = xe[:k], xe[k:]
    if family == "inverse":
        u, law_mem = _inverse_law_step(model, ps, xs, ze, zde, c, ref, T, simplified, on)
    else:
        u, law_mem = _chapter5_law_step(model, ps, xs, ze, zde, c, ref, T, design, on)
    mem = {**mem, **law_mem}
    u = ca.fmin(ca.fmax(u, -ps["u_lim"]), ps["u_lim"])
    buf = ca.vertcat(u, xs["buf"][:nb - 2])
    Bm = ca.reshape(buf, 2, MAX_DELAY_SAMPLES + 1)
    u_now, u_old = Bm @ ps["sel_now"], Bm @ ps["sel_old"]

    ys, us = ca.SX.sym("y", 2 * k + ref.size), ca.SX.sym("u", 2)
    f_plant = ca.Function("plant_rhs", [ys, us, p], [ca.vertcat(
        ys[k:2 * k], fd(ys[:k], ys[k:2 * k], us, ps["p_plant"]),
        ref.derivative(ys[2 * k:], ps["theta_star"]))])
    n_sub = max(1, math.ceil(T / MAX_SUBSTEP - 1e-9))
    yn, ua = ca.vertcat(z, zd, c), xs["ua"]
    if split_delay:
        yn, ua = _advance(f_plant, yn, ua, p, u_old, ps["tau"], ps["frac"] * T, n_sub)
        yn, ua = _advance(f_plant, yn, ua, p, u_now, ps["tau"], (1 - ps["frac"]) * T, n_sub)
    else:
        yn, ua = _advance(f_plant, yn, ua, p, u_now, ps["tau"], T, n_sub)
    z_n, zd_n, c_n = yn[:k], yn[k:2 * k], yn[2 * k:]
    parts = [z_n, zd_n, c_n, ua]
    if observer:
        xo = ca.SX.sym("xo", 2 * k)
        f_obs = ca.Function("observer_rhs", [xo, us, p], [ca.vertcat(
            xo[k:], fd(xo[:k], xo[k:], us, ps["p_inv"]))])
        h = T / n_sub
        xh = xh_use
        for _ in range(n_sub):
            xh = rk4_hold(lambda xx, _t: f_obs(xx, u, p), xh, h)
        if ekf:
            L, cov_next = _ekf_gain(f_obs, xh_use, u, p, ps, xs, C, T, 2 * k)
        else:
            L = ca.reshape(ps["L"], 2 * k, N_OUTPUTS)
        parts.append(ca.if_else(ob_new > 0.5, xh + L @ (y - C @ xh_use), x_init))
        parts.append(ob_new)
        if ekf:
            parts.append(ca.if_else(ob_new > 0.5, cov_next, ps["P0"]))
    th_cn = ref.outputs(c_n, ps["theta_star"])[0]
    tip_n = model.casadi_function("tip_deflection")(z_n, ps["p_plant"])
    parts += [mem[name] for name in memory_layout] + [buf, xs["count"] + 1,
              ca.fmax(xs["u_max"], ca.fabs(ua)), ca.fmax(xs["thd_max"], ca.fabs(zd_n[0:2])),
              ca.fmax(xs["tip_max"], ca.fabs(tip_n)),
              ca.fmax(xs["err_max"], ca.fabs(z_n[0:2] - th_cn))]
    step = ca.Function("digital_sample", [x, noise, p], [ca.vertcat(*parts)])
    R = RECORDS_PER_CALL
    X0, NZ, PP = ca.MX.sym("x", S.size), ca.MX.sym("nz", N_OUTPUTS, per_record * R), ca.MX.sym("p", PL.size)
    fold = step.mapaccum("record_step", per_record)
    rec_in = ca.MX.sym("xr", S.size)
    nz_in = ca.MX.sym("nzr", N_OUTPUTS, per_record)
    one_record = ca.Function("one_record", [rec_in, nz_in, PP],
                             [fold(rec_in, nz_in, ca.repmat(PP, 1, per_record))[:, -1]])
    outer = one_record.mapaccum("records", R)
    # mapaccum splits the noise columns into R blocks of per_record samples.
    block = compiled(ca.Function("digital_block", [X0, NZ, PP],
                                 [outer(X0, NZ, ca.repmat(PP, 1, R))]))
    tip = model.casadi_function("tip_deflection")(z, ps["p_plant"])
    th_c, th_c_d, _ = ref.outputs(c, ps["theta_star"])
    # estimation error as the reader sees it: joint angles (rad) and tip deflections (m)
    # (zero before the estimate starts)
    est_err = (ca.if_else(xs["ob"] > 0.5, ca.vertcat(
        xs["xh"][0:2] - z[0:2],
        model.casadi_function("tip_deflection")(xs["xh"][:k], ps["p_plant"]) - tip), 0)
        if observer else ca.SX.zeros(4))
    record = ca.Function("record", [x, p], [xs["ua"], th_c, th_c_d, tip,
                                            physical_bound(tip, z, zd, ps["p_plant"]), est_err])
    return DigitalLoop(S, PL, block, record, T, per_record)


def _onehot(i: int) -> np.ndarray:
    v = np.zeros(MAX_DELAY_SAMPLES + 1)
    v[min(i, MAX_DELAY_SAMPLES)] = 1.0
    return v


def pack_params(loop: DigitalLoop, *, plant, p_inv, theta_star, stabiliser, hardware,
                observer=None, gains=None, may_switch=True, k_switch=0, q_init=None) -> np.ndarray:
    """The parameter vector of ``loop`` for one run (see :func:`digital_loop`).

    ``q_init``: the deflection the estimate starts from (default q*, the terminal one).
    """
    k = len(stabiliser.z_star)
    m, frac = hardware.delay_split
    law = (dict(G0=gains[0], G1=gains[1], G2=gains[2], may_switch=float(may_switch))
           if "G0" in loop.params.slices else dict(k_switch=float(k_switch), u_star=stabiliser.u_star))
    C = observer.C if observer is not None else np.zeros((N_OUTPUTS, 2 * k))
    L = observer.L if observer is not None else np.zeros((2 * k, N_OUTPUTS))
    lim = hardware.torque_limit if hardware.torque_limit is not None else (1e300, 1e300)
    cov = dict(Qk=[], Rk=[], P0=[])
    if loop.params.slices["Qk"].stop > loop.params.slices["Qk"].start:
        cov = dict(Qk=observer.Q, Rk=observer.R, P0=observer.P)
    return loop.params.pack(p_plant=plant.as_vector(), p_inv=p_inv.as_vector(),
                            theta_star=theta_star, F=stabiliser.F, q_star=stabiliser.z_star[2:],
                            **law, **cov, L=L, C=C, sigma=hardware.sensors.sigma,
                            steps=hardware.sensors.steps, u_lim=lim, tau=hardware.motor_lag,
                            obs_box=np.radians(hardware.observer_start_deg),
                            obs_all=float(hardware.observer_scope == "all"),
                            q_init=stabiliser.z_star[2:] if q_init is None else q_init,
                            sel_now=_onehot(m), sel_old=_onehot(m + 1 if frac else m), frac=frac)


def initial_state(loop: DigitalLoop, k: int, x_hat0=None, design: AdaptiveDesign = AdaptiveDesign()):
    """The arm at rest at z = 0, controller memory cleared.

    ``x_hat0`` (2k,): the observer is running from t = 0 with this estimate (default: it
    starts by its own rule, :class:`~flexarm_runtime.hardware.Hardware`).
    """
    S = loop.state
    vals = {name: np.zeros(s.stop - s.start) for name, s in S.slices.items()}
    if "t_sw" in vals:
        vals["t_sw"][:] = -1.0
    if "beta" in vals:
        vals["beta"][:], vals["eps"][:] = design.beta0, design.eps0
    if x_hat0 is not None and vals["xh"].size:
        vals["xh"][:], vals["ob"][:] = x_hat0, 1.0     # started, from x_hat0
    return S.pack(**vals)


@dataclass
class DigitalRun:
    """Recorded states (N, nx) at times t (N,), why it ended and when."""

    t: np.ndarray
    X: np.ndarray
    outcome: str
    t_stop: float


def run_digital(loop: DigitalLoop, x0: np.ndarray, P: np.ndarray, t_end: float,
                sensors_seed: int = 0, noisy: bool = False) -> DigitalRun:
    """Advance the digital loop from t = 0 to t_end, recording on its record grid.

    The noise is drawn block by block from ``numpy.random.default_rng(sensors_seed)``
    (standard normal; the loop scales it by each channel's sigma).  A state beyond the
    physical bounds, or any non-finite entry (a diverged estimate included), ends the
    run as "unbounded".
    """
    dt = loop.sample_period * loop.per_record
    n_rec = int(round(t_end / dt))
    R = RECORDS_PER_CALL
    rng = np.random.default_rng(sensors_seed)
    quiet = np.zeros((N_OUTPUTS, loop.per_record * R))
    out, x, done = [np.asarray(x0, float)], np.asarray(x0, float), 0
    while done < n_rec:
        noise = rng.standard_normal(quiet.shape) if noisy else quiet
        block = np.array(loop.block(x, noise, P))
        block = block[:, :min(R, n_rec - done)]
        bound = np.array(loop.record.map(block.shape[1])(
            block, np.repeat(P[:, None], block.shape[1], axis=1))[4]).ravel()
        bad = np.flatnonzero(~np.all(np.isfinite(block), axis=0) | ~(bound < 1))
        if bad.size:
            out.extend(block[:, :bad[0]].T)
            return DigitalRun(dt * np.arange(len(out)), np.array(out), "unbounded",
                              dt * (done + bad[0] + 1))
        out.extend(block.T)
        x, done = block[:, -1], done + block.shape[1]
    return DigitalRun(dt * np.arange(len(out)), np.array(out), "end", dt * n_rec)
