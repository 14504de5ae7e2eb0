"""Integrate a closed loop given as CasADi SX expressions, with switching events and divergence.

A :class:`ContinuousLoop` is an autonomous ODE ``x' = f(x, p)`` (the command
generator is part of the state) with named algebraic outputs and an optional
event function; :func:`run_continuous` integrates it on a fixed output grid
with CVODES (Adams, functional iteration) over the right-hand side generated as C,
compiled and cached by content hash (:mod:`.jit`); it, locates the first time the
event function reaches zero by bisection to :data:`EVENT_TOL` seconds, and
turns a failing or diverging integration into an outcome with its time.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .jit import compiled, native

__all__ = ["ContinuousLoop", "Segment", "run_continuous", "EVENT_TOL"]

#: Accuracy of a located switching instant, s.
EVENT_TOL = 1e-9


@dataclass
class ContinuousLoop:
    """``x' = f(x, p)`` with outputs ``y(x, p)`` and an event ``g(x, p)`` (stop where g <= 0).

    Parameters
    ----------
    x, p : casadi.SX
        State and parameter symbols.
    ode : casadi.SX
        Right-hand side, same size as x.
    outputs : dict[str, casadi.SX]
        Named signals recorded on the grid (torques, command, tip deflections ...).
    event : casadi.SX, optional
        Scalar; the run stops the first time it is <= 0.
    bound : casadi.SX
        Scalar that must stay < 1 for the state to count as physical.
    """

    x: ca.SX
    p: ca.SX
    ode: ca.SX
    outputs: dict
    bound: ca.SX
    event: ca.SX | None = None
    rtol: float = 1e-10
    atol: float = 1e-10
    _cache: dict = field(default_factory=dict, repr=False)

    def _fun(self, name):
        """Compiled (C, hash-cached) functions of the loop: rhs, out, check."""
        if name not in self._cache:
            if name == "rhs":
                f = compiled(ca.Function("loop_rhs", [self.x, self.p], [self.ode]))
            elif name == "out":
                f = native(ca.Function("loop_out", [self.x, self.p],
                                       [ca.densify(y) for y in self.outputs.values()]))
            elif name == "check":
                g = self.event if self.event is not None else ca.SX(1.0)
                f = native(ca.Function("loop_check", [self.x, self.p], [g, self.bound]))
            else:
                raise KeyError(name)
            self._cache[name] = f
        return self._cache[name]

    def _dae(self, time_scaled: bool) -> dict:
        X = ca.MX.sym("x", self.x.shape[0])
        P = ca.MX.sym("p", self.p.shape[0])
        if not time_scaled:
            return {"x": X, "p": P, "ode": self._fun("rhs")(X, P)}
        T = ca.MX.sym("T")
        return {"x": X, "p": ca.vertcat(P, T), "ode": T * self._fun("rhs")(X, P)}

    def _options(self, stiff: bool) -> dict:
        # Adams with functional iteration by default: the elastic modes are undamped
        # oscillators that the step must resolve anyway, so there is no stiffness to buy
        # off with Newton steps (10 s of 3B: 55 ms against 92 ms Adams/Newton, 270 ms per
        # 2 s BDF on the SX VM; same result).  A loop with a fast real pole (chapter 5's
        # LQR gain puts one at -6e4) is stiff: BDF with Newton steps (22 s: 0.1 s against
        # 4.6 s), the Newton matrix from finite differences of the compiled RHS.
        method = {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"} \
            if stiff else {"linear_multistep_method": "adams",
                           "nonlinear_solver_iteration": "functional"}
        return {"abstol": self.atol, "reltol": self.rtol, "max_num_steps": 500000, **method}

    def grid_integrator(self, dt: float, steps: int, stiff: bool = False) -> ca.Function:
        key = ("grid", dt, steps, stiff)
        if key not in self._cache:
            self._cache[key] = ca.integrator("grid", "cvodes", self._dae(False), 0.0,
                                             list(dt * np.arange(1, steps + 1)),
                                             self._options(stiff))
        return self._cache[key]

    def span_integrator(self, stiff: bool = False) -> ca.Function:
        """x(T) from x(0) for a duration T given as the last parameter (time-scaled ODE)."""
        key = ("span", stiff)
        if key not in self._cache:
            self._cache[key] = ca.integrator("span", "cvodes", self._dae(True), 0.0, 1.0,
                                             self._options(stiff))
        return self._cache[key]

    def evaluate_outputs(self, X: np.ndarray, P: np.ndarray) -> dict:
        """Outputs at the columns of X (nx, N) -> dict name -> (N, size)."""
        vals = self._fun("out").batch(np.ascontiguousarray(X.T), P)
        return {name: v[:, :, 0] for name, v in zip(self.outputs, vals)}

    def check(self, X: np.ndarray, P: np.ndarray):
        """(event g, bound) at the columns of X (nx, N), each (N,)."""
        g, b = self._fun("check").batch(np.ascontiguousarray(X.T), P)
        return g[:, 0, 0], b[:, 0, 0]


@dataclass
class Segment:
    """Grid samples of one run: times (N,), states (N, nx); ``stop`` says why it ended."""

    t: np.ndarray
    X: np.ndarray
    stop: str                   # "end", "event" or "unbounded"
    t_stop: float
    x_stop: np.ndarray | None


def _advance(loop: ContinuousLoop, x0, P, T, stiff=False):
    try:
        x = np.array(loop.span_integrator(stiff)(x0=x0, p=np.append(P, T))["xf"]).ravel()
    except RuntimeError:
        return None
    return x if np.all(np.isfinite(x)) else None


def _locate_event(loop: ContinuousLoop, x0, P, t0, dt):
    """First g <= 0 in (t0, t0 + dt] from x0 at t0, to EVENT_TOL.

    One CVODES run on a 1 us grid brackets the crossing; bisection over that
    microsecond refines it (short spans are cheap).  The high-gain designs
    (case 3E) turn a 1e-7 s shift of the switch into 4e-6 of their figures.
    """
    fine = 1e-6
    steps = int(round(dt / fine))
    X = np.array(loop.grid_integrator(fine, steps)(x0=x0, p=P)["xf"])
    g, _ = loop.check(X, P)
    hit = np.flatnonzero(g <= 0)
    i = int(hit[0]) if hit.size else steps - 1
    x_lo = x0 if i == 0 else X[:, i - 1]
    lo, hi, x_hi = 0.0, fine, X[:, i]
    while hi - lo > EVENT_TOL:
        mid = 0.5 * (lo + hi)
        x_mid = _advance(loop, x_lo, P, mid)
        if x_mid is None:
            break
        if loop.check(x_mid[:, None], P)[0][0] <= 0:
            hi, x_hi = mid, x_mid
        else:
            lo = mid
    return t0 + i * fine + hi, x_hi


def _locate_failure(loop: ContinuousLoop, x0, P, t0, dt, steps, stiff=False):
    """First grid time in the chunk where integration fails or leaves the bounds."""
    x = x0
    for i in range(1, steps + 1):
        x = _advance(loop, x, P, dt, stiff)
        if x is None:
            return t0 + i * dt
        _, b = loop.check(x[:, None], P)
        if not b[0] < 1:
            return t0 + i * dt
    return t0 + steps * dt


def run_continuous(loop: ContinuousLoop, x0: np.ndarray, P: np.ndarray, t0: float, t_end: float,
                   dt: float = 1e-3, chunk: int = 250, use_event: bool = True,
                   stiff: bool = False) -> Segment:
    """Integrate from (t0, x0) to t_end on a grid of spacing dt, or until the event or divergence.

    Returns the grid samples including the start; on an event, ``x_stop`` is the
    state at the located instant ``t_stop`` (not on the grid).
    """
    ts, xs = [t0], [np.asarray(x0, float)]
    x, t = np.asarray(x0, float), t0
    # Start off the grid (after a switching instant): step to the next grid point first,
    # so every run samples the same instants and ends exactly at t_end.
    t_grid = np.ceil(t0 / dt - 1e-9) * dt
    if t_grid - t0 > 1e-12 and t_grid <= t_end + 1e-12:
        x_next = _advance(loop, x, P, t_grid - t0, stiff)
        if x_next is None:
            return Segment(np.array(ts), np.array(xs), "unbounded", t_grid, None)
        x, t = x_next, t_grid
        ts.append(t); xs.append(x)
    n_total = int(round((t_end - t) / dt))
    done = 0
    if use_event and loop.event is not None:
        g0, _ = loop.check(x[:, None], P)
        if g0[0] <= 0:
            return Segment(np.array(ts), np.array(xs), "event", t0, x)
    while done < n_total:
        steps = min(chunk, n_total - done)
        try:
            X = np.array(loop.grid_integrator(dt, steps, stiff)(x0=x, p=P)["xf"])
            ok = np.all(np.isfinite(X))
        except RuntimeError:
            ok = False
        if ok:
            g, b = loop.check(X, P)
            bad = np.flatnonzero(~(b < 1))
            if bad.size:
                t_fail = t + (bad[0] + 1) * dt
                ts.extend(t + dt * np.arange(1, bad[0] + 1)); xs.extend(X[:, :bad[0]].T)
                return Segment(np.array(ts), np.array(xs), "unbounded", t_fail, None)
            hit = np.flatnonzero(g <= 0) if (use_event and loop.event is not None) else []
            if len(hit):
                i = hit[0]
                x_prev = x if i == 0 else X[:, i - 1]
                t_prev = t + i * dt
                ts.extend(t + dt * np.arange(1, i + 1)); xs.extend(X[:, :i].T)
                t_ev, x_ev = _locate_event(loop, x_prev, P, t_prev, dt)
                return Segment(np.array(ts), np.array(xs), "event", t_ev, x_ev)
            ts.extend(t + dt * np.arange(1, steps + 1)); xs.extend(X.T)
            x, t, done = X[:, -1], t + steps * dt, done + steps
        else:
            t_fail = _locate_failure(loop, x, P, t, dt, steps, stiff)
            return Segment(np.array(ts), np.array(xs), "unbounded", t_fail, None)
    return Segment(np.array(ts), np.array(xs), "end", t, x)
