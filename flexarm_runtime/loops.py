"""Closed loops of the thesis assembled from the model's SX functions and the control laws.

* :func:`inverse_loop` -- chapters 3-4: plant + command generator (3.11) + inverse or
  simplified law (3.7)/(4.8) + servo-compensator (3.8) + stabiliser (3.20)-(3.24)
  switched by the parameter ``s`` (0 open, 1 closed);
* :func:`plant_stabiliser_loop` -- chapter 5's second phase: plant + reference model
  (5.2) + u = u* - F dx (5.23) with its servo-compensator (5.21).

Every numeric quantity that may change between runs (plant and inversion
parameters, theta*, gains, F, q*, u*) is a parameter of the loop, so one
compiled integrator serves every case of the same structure.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .command import CommandGenerator, ReferenceModel
from .controllers import inverse_law, inverse_stabiliser_term, plant_stabiliser_law
from .integrate import ContinuousLoop
from .model import Model

__all__ = ["Layout", "inverse_loop", "plant_stabiliser_loop", "switch_box", "physical_bound"]

#: Switching set N_s of (3.25): |theta - theta*| <= 5 deg, |theta'| <= 3 deg/s.
SWITCH_ALPHA = np.radians(5.0)
SWITCH_BETA = np.radians(3.0)
#: A state beyond these counts as diverged: tip deflection half the link, 100 rad/s, 20 rad.
MAX_TIP_FRACTION, MAX_RATE, MAX_ANGLE = 0.5, 100.0, 20.0


class Layout:
    """Named slices of a flat vector; ``sym()`` makes matching SX symbols, ``pack()`` numbers."""

    def __init__(self, **sizes: int):
        self.slices, start = {}, 0
        for name, size in sizes.items():
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def sym(self, prefix: str):
        v = ca.SX.sym(prefix, self.size)
        return v, {name: v[s] for name, s in self.slices.items()}

    def pack(self, **values) -> np.ndarray:
        missing = set(self.slices) - set(values)
        if missing:
            raise ValueError(f"missing entries: {sorted(missing)}")
        out = np.zeros(self.size)
        for name, s in self.slices.items():
            val = np.asarray(values[name], dtype=float).ravel(order="F")
            if val.size != s.stop - s.start:
                raise ValueError(f"{name} must have {s.stop - s.start} values, got {val.size}")
            out[s] = val
        return out

    def unpack(self, vec: np.ndarray, name: str):
        return np.asarray(vec)[..., self.slices[name]]


def switch_box(z, zd, theta_star) -> ca.SX:
    """<= 0 inside N_s (3.25)."""
    d = ca.vertcat(ca.fabs(z[0:2] - theta_star) / SWITCH_ALPHA - 1, ca.fabs(zd[0:2]) / SWITCH_BETA - 1)
    return ca.mmax(d)


def physical_bound(tip, z, zd, p) -> ca.SX:
    """< 1 while the state is physical (see the module constants)."""
    L1, L2 = p[0], p[1]
    return ca.mmax(ca.vertcat(ca.fabs(tip[0]) / (MAX_TIP_FRACTION * L1),
                              ca.fabs(tip[1]) / (MAX_TIP_FRACTION * L2),
                              ca.fabs(zd[0:2]) / MAX_RATE, ca.fabs(z[0:2]) / MAX_ANGLE))


@dataclass
class LoopSpec:
    loop: ContinuousLoop
    state: Layout
    params: Layout


def _plant_state(k: int, extra: dict) -> Layout:
    return Layout(z=k, zd=k, **extra)


@lru_cache(maxsize=None)
def inverse_loop(model: Model, command_poles: tuple, simplified: bool,
                 inversion_on_plant: bool = False) -> LoopSpec:
    """Chapters 3-4 closed loop, state (z, zd, c, w), parameters of :class:`Layout` ``params``.

    With ``inversion_on_plant`` the inversion reads the plant's parameters (MODEL.md's
    default reading; ``p_inv`` is then ignored), so D, h, dV/dz and the Cholesky
    factor are shared between law and plant in the generated code.
    """
    k, nx = model.k, 2 * model.k + 2
    cmd = CommandGenerator(poles=command_poles)
    S = _plant_state(k, {"c": cmd.size, "w": 2})
    PL = Layout(p_plant=12, p_inv=12, theta_star=2, G0=2, G1=2, G2=2, F=2 * nx,
                q_star=k - 2, s=1)
    x, xs = S.sym("x")
    p, ps = PL.sym("P")
    z, zd, c, w = xs["z"], xs["zd"], xs["c"], xs["w"]
    th_c, th_c_d, th_c_dd = cmd.outputs(c, ps["theta_star"])
    F = ca.reshape(ps["F"], 2, nx)
    v = ps["s"] * inverse_stabiliser_term(F, z, zd, ps["q_star"], th_c, th_c_d, w)
    p_inv = ps["p_plant"] if inversion_on_plant else ps["p_inv"]
    u = inverse_law(model.casadi_function("inversion_terms"), z, zd, p_inv, th_c, th_c_d,
                    th_c_dd, w, ps["G0"], ps["G1"], ps["G2"], v=v, simplified=simplified)
    zdd = model.casadi_function("forward_dynamics")(z, zd, u, ps["p_plant"])
    ode = ca.vertcat(zd, zdd, cmd.derivative(c, ps["theta_star"]), z[0:2] - th_c)
    tip = model.casadi_function("tip_deflection")(z, ps["p_plant"])
    loop = ContinuousLoop(x=x, p=p, ode=ode,
                          outputs={"u": u, "theta_c": th_c, "theta_c_d": th_c_d, "tip": tip},
                          bound=physical_bound(tip, z, zd, ps["p_plant"]),
                          event=switch_box(z, zd, ps["theta_star"]))
    return LoopSpec(loop, S, PL)


@lru_cache(maxsize=None)
def plant_stabiliser_loop(model: Model, reference: ReferenceModel) -> LoopSpec:
    """Chapter 5 second phase, state (z, zd, c, zs); u = u* - F dx."""
    k, nx = model.k, 2 * model.k + 2
    S = _plant_state(k, {"c": reference.size, "zs": 2})
    PL = Layout(p_plant=12, theta_star=2, F=2 * nx, q_star=k - 2, u_star=2)
    x, xs = S.sym("x")
    p, ps = PL.sym("P")
    z, zd, c, zs = xs["z"], xs["zd"], xs["c"], xs["zs"]
    th_c, th_c_d, _ = reference.outputs(c, ps["theta_star"])
    F = ca.reshape(ps["F"], 2, nx)
    u = plant_stabiliser_law(F, ps["u_star"], z, zd, ps["q_star"], th_c, th_c_d, zs)
    zdd = model.casadi_function("forward_dynamics")(z, zd, u, ps["p_plant"])
    ode = ca.vertcat(zd, zdd, reference.derivative(c, ps["theta_star"]), z[0:2] - th_c)
    tip = model.casadi_function("tip_deflection")(z, ps["p_plant"])
    loop = ContinuousLoop(x=x, p=p, ode=ode,
                          outputs={"u": u, "theta_c": th_c, "theta_c_d": th_c_d, "tip": tip},
                          bound=physical_bound(tip, z, zd, ps["p_plant"]))
    return LoopSpec(loop, S, PL)
