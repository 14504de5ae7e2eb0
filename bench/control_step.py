"""One control step of each controller (n = 2) as generated, compiled C, for the controller rows.

Each law is built exactly as the closed loops build it (``loops.py``, ``sampled.py``) on SX
symbols, wrapped as ``law(x, P) -> u``, generated with CasADi's CodeGenerator plus a batch loop
(as derive's generated code has), compiled with ``flexarm_runtime.build.compile_library`` and
loaded with ``flexarm_runtime.compiled.CompiledLibrary``.
"""
from __future__ import annotations

import hashlib
from collections import Counter
from pathlib import Path

import casadi as ca
import numpy as np

from derive.c_templates import batch_loop


CONTROLLERS = ("inverse", "simplified", "stabiliser_ch3", "stabiliser_ch5", "adaptive")
LABELS = {
    "inverse": "inverse law (3.7), complete",
    "simplified": "simplified inverse law (4.8)",
    "stabiliser_ch3": "ch. 3 stabiliser u_s = D2^-1 v, v = -F x_tilde",
    "stabiliser_ch5": "ch. 5 stabiliser u = u* - F dx (5.23)",
    "adaptive": "adaptive law (5.11)-(5.13), simplified Pi",
}


def build_laws(model) -> dict[str, ca.Function]:
    """name -> SX Function law(x, P) -> u (2,) (adaptive: also beta_hat' (4,))."""
    from flexarm_runtime.command import CommandGenerator, ReferenceModel
    from flexarm_runtime.controllers import (AdaptiveDesign, adaptive_law, inverse_law,
                                             inverse_stabiliser_term, plant_stabiliser_law, solve2)
    from flexarm_runtime.loops import Layout
    k, nx = model.k, 2 * model.k + 2
    inv = model.casadi_function("inversion_terms")
    laws = {}
    cmd = CommandGenerator()
    S = Layout(z=k, zd=k, c=cmd.size, w=2)
    for name, simplified in (("inverse", False), ("simplified", True)):
        PL = Layout(p_inv=12, G0=2, G1=2, G2=2)
        x, xs = S.sym("x")
        p, ps = PL.sym("P")
        th_c, th_c_d, th_c_dd = cmd.outputs(xs["c"], None)
        u = inverse_law(inv, xs["z"], xs["zd"], ps["p_inv"], th_c, th_c_d, th_c_dd, xs["w"],
                        ps["G0"], ps["G1"], ps["G2"], simplified=simplified)
        laws[name] = (ca.Function(name, [x, p], [ca.densify(u)], ["x", "P"], ["u"]), S, PL)
    # Chapter 3 stabiliser alone: u_s = D2^-1 v (3.20), v = -F x_tilde (3.24).
    PL = Layout(p_inv=12, F=2 * nx, q_star=k - 2)
    x, xs = S.sym("x")
    p, ps = PL.sym("P")
    th_c, th_c_d, _ = cmd.outputs(xs["c"], None)
    _, D2, _ = inv(xs["z"], xs["zd"], ps["p_inv"])
    v = inverse_stabiliser_term(ca.reshape(ps["F"], 2, nx), xs["z"], xs["zd"], ps["q_star"],
                                th_c, th_c_d, xs["w"])
    laws["stabiliser_ch3"] = (ca.Function("stabiliser_ch3", [x, p], [ca.densify(solve2(D2, v))],
                                          ["x", "P"], ["u"]), S, PL)
    # Chapter 5 stabiliser (5.23).
    ref = ReferenceModel()
    S5 = Layout(z=k, zd=k, c=ref.size, zs=2)
    PL = Layout(theta_star=2, F=2 * nx, q_star=k - 2, u_star=2)
    x, xs = S5.sym("x")
    p, ps = PL.sym("P")
    th_c, th_c_d, _ = ref.outputs(xs["c"], ps["theta_star"])
    u = plant_stabiliser_law(ca.reshape(ps["F"], 2, nx), ps["u_star"], xs["z"], xs["zd"],
                             ps["q_star"], th_c, th_c_d, xs["zs"])
    laws["stabiliser_ch5"] = (ca.Function("stabiliser_ch5", [x, p], [ca.densify(u)],
                                          ["x", "P"], ["u"]), S5, PL)
    # Adaptive law, as sampled.py wires it.
    ad = AdaptiveDesign()
    SA = Layout(z=k, zd=k, c=ref.size, beta=4, eps=1)
    PL = Layout(theta_star=2)
    x, xs = SA.sym("x")
    p, ps = PL.sym("P")
    z, zd = xs["z"], xs["zd"]
    th_c, th_c_d, _ = ref.outputs(xs["c"], ps["theta_star"])
    u, rate = adaptive_law(ad, z[0:2] - th_c, zd[0:2] - th_c_d, xs["beta"], xs["eps"])
    laws["adaptive"] = (ca.Function("adaptive", [x, p], [ca.densify(u), ca.densify(rate)],
                                    ["x", "P"], ["u", "beta_rate"]), SA, PL)
    return laws


def compile_laws(laws: dict, folder: Path):
    """Generate one C file with every law and its ``_batch`` loop; compile; load."""
    from flexarm_runtime.build import compile_library
    from flexarm_runtime.compiled import CompiledLibrary
    folder.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator("flexarm_control", {"with_header": False, "casadi_real": "double",
                                              "casadi_int": "long long int"})
    manifest = {}
    for name, (f, _, _) in laws.items():
        cg.add(f)
        manifest[name] = {
            "inputs": [[f.name_in(i), f.size1_in(i), f.size2_in(i)] for i in range(f.n_in())],
            "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)]
                        for i in range(f.n_out())]}
    cg.generate(str(folder) + "/")
    src = folder / "flexarm_control.c"
    text = src.read_text()
    for name, (f, _, _) in laws.items():
        text += batch_loop(name, f.n_in(), f.n_out())
    src.write_text(text)
    digest = hashlib.sha256(text.encode()).hexdigest()
    so = compile_library(src, digest, "flexarm_control")
    return CompiledLibrary(so, manifest), text


_TRANSCENDENTAL = ("SIN", "COS", "TAN", "EXP", "LOG", "POW", "CONSTPOW", "SQRT", "ATAN",
                   "ATAN2", "ASIN", "ACOS", "SINH", "COSH", "TANH", "ERF", "HYPOT")


def op_counts(f: ca.Function) -> dict[str, int]:
    """Counts of the SX algorithm's operations by kind (from Function.instruction_id)."""
    names = {getattr(ca, a): a[3:] for a in dir(ca) if a.startswith("OP_")}
    c = Counter(names.get(f.instruction_id(i), str(f.instruction_id(i)))
                for i in range(f.n_instructions()))
    out = {"instructions": f.n_instructions(),
           "mul": c["MUL"] + c["SQ"] + c["TWICE"],
           "add/sub": c["ADD"] + c["SUB"] + c["NEG"],
           "div": c["DIV"] + c["INV"],
           "transcendental": sum(c[t] for t in _TRANSCENDENTAL),
           "const": c["CONST"], "in/out": c["INPUT"] + c["OUTPUT"]}
    out["other"] = out["instructions"] - sum(out[k] for k in ("mul", "add/sub", "div",
                                                            "transcendental", "const", "in/out"))
    out["flops"] = out["mul"] + out["add/sub"] + out["div"] + out["transcendental"]
    out["_raw"] = dict(c)
    return out


def sample_inputs(model, laws: dict, rng) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A plausible (x, P) per law: the 3B stabiliser design, a state near the set point."""
    from flexarm_runtime.params import ArmParams
    from flexarm_runtime.simulate import THETA_STAR, _inverse_design, _plant_design
    P0 = ArmParams.nominal()
    d3 = _inverse_design(model, P0, 2.0, None)
    d5 = _plant_design(model, P0, 2.0, 2.0, "place")
    out = {}
    for name, (f, S, PL) in laws.items():
        x = rng.uniform(-0.1, 0.1, S.size)
        x[:2] += THETA_STAR
        vals = {"p_inv": P0.as_vector(), "G0": [2000.0] * 2, "G1": [400.0] * 2, "G2": [30.0] * 2,
                "theta_star": THETA_STAR}
        if name == "stabiliser_ch3":
            vals.update(F=d3.F, q_star=d3.z_star[2:])
        if name == "stabiliser_ch5":
            vals.update(F=d5.F, q_star=d5.z_star[2:], u_star=d5.u_star)
        if name == "adaptive":
            x[S.slices["beta"]] = 200.0
            x[S.slices["eps"]] = 0.1
        out[name] = (x, PL.pack(**{k: vals[k] for k in PL.slices}))
    return out
