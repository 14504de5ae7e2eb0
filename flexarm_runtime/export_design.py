"""What ``flexarm export-controller`` exports: a case's controller as data, and its Python step.

A case's controller reads the measured plant state ``x = (z, zd)`` (2k numbers,
MODEL.md order) and the time ``t`` and returns the joint torques.  Its memory
(command generator or reference model, servo-compensator integral, switched
flag, chapter 5's adaptive beta_hat and eps) advances by the discrete rule
below over ``dt = t - t_prev``, the same in the exported C and in
:class:`ReferenceController`:

* first call: ``dt = 0``, memory as :meth:`ExportSpec.initial_memory` (all at rest);
* command generator (3.11) / reference model (5.2): one classical RK4 step of
  length dt, theta* held (``command.CommandGenerator`` / ``ReferenceModel``);
* servo integrals (``w`` of 3.8, ``zs`` of 5.21) of e = theta - theta_c: the
  trapezoid rule ``w += dt/2 (e_prev + e_now)``, e_now with the new theta_c;
  ``zs`` starts at 0 at the switch (as simulate.py starts it);
* chapter 5 adaptation, as sampled.py's zero-order hold: ``beta += dt beta_rate``
  (the rate of the previous step) and ``eps *= exp(-n8 dt)``;
* switching, chapters 3-4: at the first step whose state is in N_s (3.25,
  ``loops.switch_box`` <= 0) the stabiliser closes and stays closed; chapter 5:
  at the first step with ``t >= switch_time`` the law becomes u* - F dx (5.23);
* the torque is the law at the new memory and the current state.

The numbers (gains, F, q*, u*, theta*, the inversion's arm) come from the same
design functions :mod:`.simulate` runs (``_inverse_design``, ``_plant_design``,
``tracking_gains``), never copied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .cases import Case, get_case
from .command import CommandGenerator, ReferenceModel, characteristic, tracking_gains
from .controllers import AdaptiveDesign, adaptive_law, inverse_law, inverse_stabiliser_term, \
    plant_stabiliser_law
from .loops import SWITCH_ALPHA, SWITCH_BETA, switch_box
from .model import Model, load_model
from .params import ArmParams
from .simulate import DEFAULT_SAMPLE_RATE, THETA_STAR, TRACKING_POLES, _inverse_design, \
    _plant_design

__all__ = ["ExportSpec", "export_spec", "ReferenceController", "CODES", "DEFAULT_RATES"]

#: Return codes of a step (C and Python): >= 0 the torque is valid.
CODES = {"OK": 0, "LONG_STEP": 1, "BAD_ARG": -1, "BAD_TIME": -2, "BAD_STATE": -3,
         "BAD_TORQUE": -4}
#: Default nominal step rate by chapter, Hz: the sampled laws need a fast hold on this arm
#: (chapters 3-4 capture from about 100 kHz, chapter 5 needs 1 MHz; docs/report_parts/export.md).
DEFAULT_RATES = {3: 100_000.0, 4: 100_000.0, 5: DEFAULT_SAMPLE_RATE}


@dataclass
class ExportSpec:
    """A case's controller ready to render: sizes, parameter fields and CasADi laws.

    ``params`` and ``memory`` are ordered lists of ``(name, ctype, shape, comment)``;
    ``defaults`` holds the case's parameter values by name; ``laws`` maps a law's
    name to its SX ``casadi.Function`` (inputs named as the C arguments).
    """

    case: Case
    n: int
    k: int
    rate: float
    kind: str                      # "inverse" (chapters 3-4) or "plant" (chapter 5)
    params: list
    memory: list
    defaults: dict
    laws: dict
    law_inputs: dict               # law name -> list of (input name, "x" | "mem" | "param")
    notes: list = field(default_factory=list)

    @property
    def nx(self) -> int:
        """Length of the measured state x = (z, zd)."""
        return 2 * self.k

    def initial_memory(self) -> dict:
        """Memory at the first call (before any step), by field name."""
        mem = {name: np.zeros(shape) if shape else 0 for name, _, shape, _ in self.memory}
        if self.kind == "plant":
            mem["beta"] = np.array(self.defaults["beta0"], float)
            mem["eps"] = float(self.defaults["eps0"])
        return mem


def _f(name, ins, outs, in_names, out_names):
    return ca.Function(name, ins, [ca.densify(o) for o in outs], in_names, out_names)


def _inverse_spec(model: Model, case: Case, plant: ArmParams, design: ArmParams):
    k, nxs = model.k, 2 * model.k + 2
    d = _inverse_design(model, design, case.elastic_shift, case.elastic_poles)
    G0, G1, G2 = tracking_gains(TRACKING_POLES)
    _, a2, a1, a0 = characteristic(case.command_poles)
    cmd = CommandGenerator(poles=tuple(case.command_poles))
    params = [
        ("p_inv", "double", (12,), "arm the inversion evaluates (MODEL.md names, SI): "
         + ", ".join(ArmParams.names())),
        ("theta_star", "double", (2,), "set point theta*, rad"),
        ("G0", "double", (2,), "servo-compensator gain (3.8)"),
        ("G1", "double", (2,), "tracking gain on theta - theta_c"),
        ("G2", "double", (2,), "tracking gain on theta' - theta_c'"),
        ("F", "double", (2, nxs), "stabiliser gain, v = -F x_tilde (3.24), x_tilde = "
         "(theta - theta_c, q - q*, theta' - theta_c', q', w)"),
        ("q_star", "double", (k - 2,), "static deflection q* at theta*"),
        ("cmd_a", "double", (3,), "command generator (3.11) a2, a1, a0: "
         "theta_c''' = -a2 theta_c'' - a1 theta_c' - a0 (theta_c - theta*)"),
        ("switch_alpha", "double", (), "N_s (3.25): |theta - theta*| <= alpha, rad"),
        ("switch_beta", "double", (), "N_s (3.25): |theta'| <= beta, rad/s"),
        ("stabiliser", "int", (), "1: stabiliser switched on by N_s (stays on); 0: never"),
        ("max_dt", "double", (), "a step longer than this, s, returns FLEXARM_CTRL_LONG_STEP"),
    ]
    defaults = {"p_inv": plant.as_vector(), "theta_star": THETA_STAR, "G0": G0, "G1": G1,
                "G2": G2, "F": d.F, "q_star": d.z_star[2:], "cmd_a": np.array([a2, a1, a0]),
                "switch_alpha": SWITCH_ALPHA, "switch_beta": SWITCH_BETA,
                "stabiliser": int(case.stabiliser == "switched")}
    memory = [("started", "int", (), "0 before the first step"),
              ("switched", "int", (), "1 once the stabiliser is on"),
              ("t_prev", "double", (), "time of the previous step, s"),
              ("c", "double", (6,), "command generator state (theta_c, theta_c', theta_c'')"),
              ("w", "double", (2,), "servo-compensator integral of theta - theta_c"),
              ("e_prev", "double", (2,), "theta - theta_c at the previous step")]
    x = ca.SX.sym("x", 2 * k)
    c, w, s = ca.SX.sym("c", 6), ca.SX.sym("w", 2), ca.SX.sym("s")
    p_inv, ts = ca.SX.sym("p_inv", 12), ca.SX.sym("theta_star", 2)
    g0, g1, g2 = ca.SX.sym("G0", 2), ca.SX.sym("G1", 2), ca.SX.sym("G2", 2)
    F_T, q_star = ca.SX.sym("F_T", nxs, 2), ca.SX.sym("q_star", k - 2)
    z, zd = x[:k], x[k:]
    th_c, th_c_d, th_c_dd = cmd.outputs(c, ts)
    v = s * inverse_stabiliser_term(F_T.T, z, zd, q_star, th_c, th_c_d, w)
    u = inverse_law(model.casadi_function("inversion_terms"), z, zd, p_inv, th_c, th_c_d,
                    th_c_dd, w, g0, g1, g2, v=v, simplified=case.controller == "simplified")
    law = _f("law", [x, c, w, s, p_inv, ts, g0, g1, g2, F_T, q_star], [u],
             ["x", "c", "w", "s", "p_inv", "theta_star", "G0", "G1", "G2", "F", "q_star"], ["u"])
    inputs = [("x", "x"), ("c", "mem"), ("w", "mem"), ("s", "switched")] + \
        [(nm, "param") for nm in ("p_inv", "theta_star", "G0", "G1", "G2", "F", "q_star")]
    eq = "4.8" if case.controller == "simplified" else "3.7"
    notes = [f"controller {case.controller} law ({eq}) with servo-compensator (3.8); "
             f"stabiliser {case.stabiliser}; "
             f"command poles {list(map(str, case.command_poles))}"]
    return "inverse", params, memory, defaults, {"law": law}, {"law": inputs}, notes


def _plant_spec(model: Model, case: Case, plant: ArmParams, design: ArmParams):
    k, nxs = model.k, 2 * model.k + 2
    d = _plant_design(model, design, 2.0, 2.0, "place")   # simulate()'s default stabiliser_opts
    ref, ad = ReferenceModel(), AdaptiveDesign()
    params = [
        ("theta_star", "double", (2,), "set point theta*, rad"),
        ("F", "double", (2, nxs), "stabiliser gain, u = u* - F dx (5.23), dx = "
         "(theta - theta_c, q - q*, theta' - theta_c', q', zs)"),
        ("q_star", "double", (k - 2,), "static deflection q* at theta*"),
        ("u_star", "double", (2,), "holding torque u* at theta*, N m"),
        ("ref", "double", (3,), "reference model (5.2): filter pole, -2 zeta omega_n, omega_n^2"),
        ("beta0", "double", (4,), "initial beta_hat (5.5)"),
        ("eps0", "double", (), "initial boundary layer eps"),
        ("n8", "double", (), "eps' = -n8 eps"),
        ("switch_time", "double", (), "adaptive law until this time, u* - F dx from it, s"),
        ("adaptive", "int", (), "1: adaptive law before switch_time; 0: zero torque (case 5A0)"),
        ("max_dt", "double", (), "a step longer than this, s, returns FLEXARM_CTRL_LONG_STEP"),
    ]
    defaults = {"theta_star": THETA_STAR, "F": d.F, "q_star": d.z_star[2:], "u_star": d.u_star,
                "ref": np.array([ref.filter_pole, -2 * ref.zeta * ref.omega_n, ref.omega_n**2]),
                "beta0": np.array(ad.beta0, float), "eps0": ad.eps0, "n8": ad.n8,
                "switch_time": float(case.switch_time or 0.0),
                "adaptive": int(case.controller == "adaptive")}
    memory = [("started", "int", (), "0 before the first step"),
              ("switched", "int", (), "1 once u* - F dx acts"),
              ("t_prev", "double", (), "time of the previous step, s"),
              ("c", "double", (6,), "reference model state (r, theta_c, theta_c')"),
              ("beta", "double", (4,), "adaptive beta_hat"),
              ("eps", "double", (), "adaptive boundary layer"),
              ("beta_rate", "double", (4,), "beta_hat' of the previous step"),
              ("zs", "double", (2,), "servo-compensator integral (5.21), from the switch on"),
              ("e_prev", "double", (2,), "theta - theta_c at the previous step")]
    x = ca.SX.sym("x", 2 * k)
    c, ts = ca.SX.sym("c", 6), ca.SX.sym("theta_star", 2)
    beta, eps, zs = ca.SX.sym("beta", 4), ca.SX.sym("eps"), ca.SX.sym("zs", 2)
    F_T, q_star = ca.SX.sym("F_T", nxs, 2), ca.SX.sym("q_star", k - 2)
    u_star = ca.SX.sym("u_star", 2)
    z, zd = x[:k], x[k:]
    th_c, th_c_d, _ = ref.outputs(c, ts)
    u_a, rate = adaptive_law(ad, z[0:2] - th_c, zd[0:2] - th_c_d, beta, eps)
    u_s = plant_stabiliser_law(F_T.T, u_star, z, zd, q_star, th_c, th_c_d, zs)
    laws = {"adaptive": _f("adaptive", [x, c, beta, eps, ts], [u_a, rate],
                           ["x", "c", "beta", "eps", "theta_star"], ["u", "beta_rate"]),
            "stab": _f("stab", [x, c, zs, ts, F_T, q_star, u_star], [u_s],
                       ["x", "c", "zs", "theta_star", "F", "q_star", "u_star"], ["u"])}
    inputs = {"adaptive": [("x", "x"), ("c", "mem"), ("beta", "mem"), ("eps", "mem"),
                           ("theta_star", "param")],
              "stab": [("x", "x"), ("c", "mem"), ("zs", "mem")]
              + [(nm, "param") for nm in ("theta_star", "F", "q_star", "u_star")]}
    if case.controller == "none":
        laws.pop("adaptive")
        inputs.pop("adaptive")
    notes = [f"controller {case.controller} (5.11)-(5.13) until switch_time, then u* - F dx "
             "(5.23), pole shift -|Re| - 2 (simulate's default)"]
    return "plant", params, memory, defaults, laws, inputs, notes


def export_spec(case: Case | str, n: int = 2, rate: float | None = None,
                design_params: ArmParams | None = None) -> ExportSpec:
    """The controller of ``case`` as :class:`ExportSpec`, designed as :func:`.simulate.simulate` is.

    Parameters
    ----------
    case : Case or str
        Case id ("3B", ...), any of ``flexarm cases``.
    n : int
        Modes per link of the model the laws use.
    rate : float, optional
        Nominal step rate, Hz (default :data:`DEFAULT_RATES`); steps longer than
        2 / rate are flagged.
    design_params : ArmParams, optional
        Arm the stabiliser is designed for (default nominal); the inversion uses
        the case's arm (design arm with the case's payload), as simulate's default.
    """
    case = get_case(case) if isinstance(case, str) else case
    rate = DEFAULT_RATES[case.chapter] if rate is None else float(rate)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive frequency in Hz, got {rate}")
    model = load_model(n)
    design = design_params or ArmParams.nominal()
    plant = design.replace(**case.plant)
    build = _inverse_spec if case.chapter in (3, 4) else _plant_spec
    kind, params, memory, defaults, laws, inputs, notes = build(model, case, plant, design)
    defaults["max_dt"] = 2.0 / rate
    return ExportSpec(case=case, n=n, k=model.k, rate=rate, kind=kind, params=params,
                      memory=memory, defaults=defaults, laws=laws, law_inputs=inputs,
                      notes=notes)


def _rk4(f, c, h):
    k1 = f(c)
    k2 = f(c + h / 2 * k1)
    k3 = f(c + h / 2 * k2)
    k4 = f(c + h * k3)
    return c + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class ReferenceController:
    """The exported controller's step in Python: numpy memory updates, CasADi-evaluated laws.

    The command generator's right-hand side is :mod:`.command`'s, the switch test
    :func:`.loops.switch_box`'s, each evaluated by CasADi; the module docstring
    states the discrete rule.  ``params`` (by name) default to the spec's.
    """

    def __init__(self, spec: ExportSpec, params: dict | None = None):
        self.spec = spec
        self.p = {**spec.defaults, **(params or {})}
        self.mem = spec.initial_memory()
        if spec.kind == "plant":
            self.mem["beta"] = np.array(self.p["beta0"], float)
            self.mem["eps"] = float(self.p["eps0"])
        ts = ca.SX.sym("ts", 2)
        x = ca.SX.sym("x", spec.nx)
        box = ca.Function("box", [x, ts], [switch_box(x[:spec.k], x[spec.k:], ts)])
        self._box_buf, self._box_run = box.buffer()
        self._box_out = np.zeros(1)
        self._box_buf.set_res(0, memoryview(self._box_out))
        self._theta_c = slice(0, 2) if spec.kind == "inverse" else slice(2, 4)
        self._buffers = {}
        for name, f in spec.laws.items():   # CasADi's buffered evaluation: no per-call conversions
            buf, run = f.buffer()
            outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
            for i, o in enumerate(outs):
                buf.set_res(i, memoryview(o))
            self._buffers[name] = (buf, run, outs)

    def rhs(self, c: np.ndarray) -> np.ndarray:
        """The command's right-hand side: :mod:`.command`'s formula, written out in numpy.

        Same operations in the same order as ``CommandGenerator.derivative`` /
        ``ReferenceModel.derivative`` (the test checks it bit for bit against them).
        """
        p, ts = self.p, np.asarray(self.p["theta_star"], float)
        d = np.empty(6)
        if self.spec.kind == "inverse":
            a2, a1, a0 = p["cmd_a"]
            d[0:2], d[2:4] = c[2:4], c[4:6]
            d[4:6] = -a2 * c[4:6] - a1 * c[2:4] - a0 * (c[0:2] - ts)
        else:
            fp, cc, kk = p["ref"]
            d[0:2], d[2:4] = fp * (ts - c[0:2]), c[4:6]
            d[4:6] = cc * c[4:6] - kk * (c[2:4] - c[0:2])
        return d

    def _in_ns(self, x, ts) -> bool:
        """loops.switch_box(z, zd, theta*) <= 0, evaluated by CasADi."""
        if self.p["switch_alpha"] != SWITCH_ALPHA or self.p["switch_beta"] != SWITCH_BETA:
            raise ValueError("the reference evaluates loops.switch_box: keep switch_alpha/beta")
        xa, tsa = np.ascontiguousarray(x, float), np.ascontiguousarray(ts, float)
        self._box_buf.set_arg(0, memoryview(xa))
        self._box_buf.set_arg(1, memoryview(tsa))
        self._box_run()
        return bool(self._box_out[0] <= 0)

    def _arg(self, name, source, x):
        if source == "x":
            return x
        if source == "switched":
            return float(self.mem["switched"])
        if source == "mem":
            return self.mem[name]
        return np.asarray(self.p[name]).T if name == "F" else self.p[name]   # F as F_T (nxs, 2)

    def _law(self, name, x):
        buf, run, outs = self._buffers[name]
        args = [np.ascontiguousarray(self._arg(nm, src, x), dtype=float).ravel(order="F")
                for nm, src in self.spec.law_inputs[name]]
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        run()
        return [o.copy() for o in outs]

    def step(self, x, t: float):
        """(code, u (2,)) at state x (2k,) and time t; memory advances only if code >= 0."""
        x = np.asarray(x, float)
        if x.shape != (self.spec.nx,) or not np.all(np.isfinite(x)):
            return CODES["BAD_STATE"], np.zeros(2)
        saved = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.mem.items()}
        m, p, ts = self.mem, self.p, np.asarray(self.p["theta_star"], float)
        if not math.isfinite(t) or (m["started"] and t < m["t_prev"]):
            return CODES["BAD_TIME"], np.zeros(2)
        dt = t - m["t_prev"] if m["started"] else 0.0
        if m["started"]:
            m["c"] = _rk4(self.rhs, m["c"], dt)
        e_now = x[0:2] - m["c"][self._theta_c]
        if self.spec.kind == "inverse":
            if m["started"]:
                m["w"] = m["w"] + dt / 2 * (m["e_prev"] + e_now)
            if p["stabiliser"] and not m["switched"] and self._in_ns(x, ts):
                m["switched"] = 1
            u = self._law("law", x)[0]
        else:
            if m["started"] and not m["switched"]:
                m["beta"] = m["beta"] + dt * m["beta_rate"]
                m["eps"] = m["eps"] * math.exp(-p["n8"] * dt)
            elif m["started"]:
                m["zs"] = m["zs"] + dt / 2 * (m["e_prev"] + e_now)
            if not m["switched"] and t >= p["switch_time"]:
                m["switched"], m["zs"] = 1, np.zeros(2)
            if m["switched"]:
                u = self._law("stab", x)[0]
            elif p["adaptive"] and "adaptive" in self.spec.laws:   # the C: u = 0 without it
                u, m["beta_rate"] = self._law("adaptive", x)
            else:
                u = np.zeros(2)
        m["e_prev"], m["t_prev"], m["started"] = e_now, float(t), 1
        if not np.all(np.isfinite(u)):
            self.mem = saved
            return CODES["BAD_TORQUE"], np.zeros(2)
        return (CODES["LONG_STEP"] if dt > p["max_dt"] else CODES["OK"]), u
