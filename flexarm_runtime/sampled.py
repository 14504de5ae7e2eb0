"""Chapter 5's adaptive phase as a sampled-data loop (zero-order hold), rolled inside CasADi.

The adaptive law (5.11) is high-gain: its boundary layer eps(t) -> 0 makes it
effectively discontinuous, so it is run as a digital controller.  Every sample
period T the law reads the state, holds its torque, and integrates its
adaptation (beta_hat += T beta_hat', eps *= exp(-n8 T)); the plant and the
reference model advance over T by RK4 steps of at most :data:`MAX_SUBSTEP`.
One sample is an SX function; ``fold`` rolls many samples into one call, so
no Python runs per sample.  Running maxima of |u|, |theta'|, |tip| and
|theta - theta_c| are part of the state: peaks between recorded points are not lost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .command import ReferenceModel
from .controllers import AdaptiveDesign, adaptive_law
from .loops import Layout, physical_bound
from .jit import compiled
from .model import Model

__all__ = ["AdaptiveLoop", "adaptive_loop", "run_adaptive", "rk4_hold", "MAX_SUBSTEP"]

#: Largest RK4 step of the plant inside one sample, s (h * 1400 rad/s = 0.14).
MAX_SUBSTEP = 1e-4


def rk4_hold(f, y, h):
    """One classical RK4 step of ``y' = f(y, t)`` from t = 0 over h (SX); t is the time into the step."""
    k1 = f(y, 0)
    k2 = f(y + h / 2 * k1, h / 2)
    k3 = f(y + h / 2 * k2, h / 2)
    k4 = f(y + h * k3, h)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class AdaptiveLoop:
    state: Layout
    params: Layout
    macro: ca.Function      # (x, P) -> x after `per_record` samples
    record: ca.Function     # (x, P) -> (u, theta_c, theta_c_d, tip, bound) at the sample
    sample_period: float
    per_record: int


@lru_cache(maxsize=None)
def adaptive_loop(model: Model, reference: ReferenceModel, design: AdaptiveDesign,
                  sample_period: float, record_every: float = 1e-3) -> AdaptiveLoop:
    """Build the sampled adaptive loop for one sample period T (s)."""
    k = model.k
    per_record = int(round(record_every / sample_period))
    if per_record < 1 or abs(per_record * sample_period - record_every) > 1e-12:
        raise ValueError(f"record interval {record_every} s must be a multiple of the sample "
                         f"period {sample_period} s")
    S = Layout(z=k, zd=k, c=reference.size, beta=4, eps=1, u_max=2, thd_max=2, tip_max=2,
               err_max=2)
    PL = Layout(p_plant=12, theta_star=2)
    x, xs = S.sym("x")
    p, ps = PL.sym("P")
    z, zd, c = xs["z"], xs["zd"], xs["c"]
    fd = model.casadi_function("forward_dynamics")
    tipf = model.casadi_function("tip_deflection")
    th_c, th_c_d, _ = reference.outputs(c, ps["theta_star"])
    u, beta_rate = adaptive_law(design, z[0:2] - th_c, zd[0:2] - th_c_d, xs["beta"], xs["eps"])

    # Plant + reference model over one sample with u held: RK4 substeps.
    y = ca.vertcat(z, zd, c)
    ys = ca.SX.sym("y", y.shape[0])
    us = ca.SX.sym("u", 2)
    f_rhs = ca.Function("rhs", [ys, us, p], [ca.vertcat(
        ys[k:2 * k], fd(ys[:k], ys[k:2 * k], us, ps["p_plant"]),
        reference.derivative(ys[2 * k:], ps["theta_star"]))])
    n_sub = max(1, math.ceil(sample_period / MAX_SUBSTEP - 1e-9))
    h = sample_period / n_sub
    yn = y
    for _ in range(n_sub):
        yn = rk4_hold(lambda yy, _t: f_rhs(yy, u, p), yn, h)
    z_n, zd_n, c_n = yn[:k], yn[k:2 * k], yn[2 * k:]
    th_cn, _, _ = reference.outputs(c_n, ps["theta_star"])
    tip_n = tipf(z_n, ps["p_plant"])
    x_next = ca.vertcat(
        z_n, zd_n, c_n,
        xs["beta"] + sample_period * beta_rate,
        xs["eps"] * math.exp(-design.n8 * sample_period),
        ca.fmax(xs["u_max"], ca.fabs(u)),
        ca.fmax(xs["thd_max"], ca.fabs(zd_n[0:2])),
        ca.fmax(xs["tip_max"], ca.fabs(tip_n)),
        ca.fmax(xs["err_max"], ca.fabs(z_n[0:2] - th_cn)))
    step = ca.Function("adaptive_sample", [x, p], [x_next])
    macro = compiled(step.fold(per_record))
    tip = tipf(z, ps["p_plant"])
    record = ca.Function("record", [x, p], [u, th_c, th_c_d, tip,
                                            physical_bound(tip, z, zd, ps["p_plant"])])
    return AdaptiveLoop(S, PL, macro, record, sample_period, per_record)


def run_adaptive(loop: AdaptiveLoop, x0: np.ndarray, P: np.ndarray, t_end: float,
                 check_every: int = 50):
    """Run the sampled loop from t = 0 to t_end; record every ``per_record`` samples.

    Returns ``(t (N,), X (N, nx), outcome, t_stop)``; outcome "unbounded" stops at
    the first recorded state beyond the physical bounds or non-finite.
    """
    dt = loop.sample_period * loop.per_record
    n_rec = int(round(t_end / dt))
    xs = [np.asarray(x0, float)]
    x = xs[0]
    for i in range(1, n_rec + 1):
        x = np.array(loop.macro(x, P)).ravel()     # per_record samples in compiled C
        xs.append(x)
        if i % check_every == 0 or i == n_rec:
            block = np.array(xs[-check_every:]).T
            bound = np.array(loop.record.map(block.shape[1])(
                block, np.repeat(P[:, None], block.shape[1], axis=1))[4]).ravel()
            bad = np.flatnonzero(~np.all(np.isfinite(block), axis=0) | ~(bound < 1))
            if bad.size:
                first = len(xs) - block.shape[1] + bad[0]
                t = dt * np.arange(first)
                return t, np.array(xs[:first]), "unbounded", dt * first
    return dt * np.arange(n_rec + 1), np.array(xs), "end", dt * n_rec
