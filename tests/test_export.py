"""flexarm export-controller: the standalone C controller, its Python reference, the runtime.

Agreement criterion for torques, C against :class:`ReferenceController`:
|u_C - u_ref| <= 1e-12 * max(1 N m, |u_ref|) per joint and step (in practice the two
are bit-identical: same IEEE operations in the same order, -std=c99 contracts no FMA).
"""
from __future__ import annotations

import subprocess

import casadi as ca
import numpy as np
import pytest

from flexarm_runtime.cases import all_cases
from flexarm_runtime.cli import main
from flexarm_runtime.command import CommandGenerator, ReferenceModel
from flexarm_runtime.export_c import STRICT_FLAGS, compile_c, render, write_export
from flexarm_runtime.export_check import CController, build_shared, lockstep
from flexarm_runtime.export_design import CODES, ReferenceController, export_spec

TOL = 1e-12


def _agree(u_ref, u_c):
    return np.all(np.abs(u_c - u_ref) <= TOL * np.maximum(1.0, np.abs(u_ref)))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """case id -> (spec, folder, shared library), built once per module."""
    cache = {}

    def get(cid, rate=None):
        key = (cid, rate)
        if key not in cache:
            spec = export_spec(cid, rate=rate)
            d = tmp_path_factory.mktemp(f"export_{cid}")
            write_export(render(spec), d)
            cache[key] = (spec, d, build_shared(d))
        return cache[key]
    return get


@pytest.mark.parametrize("cid", ["3B", "4A", "5A", "5A0"])
def test_strict_compile_no_warning_no_allocation_and_main_runs(exported, cid):
    spec, d, _ = exported(cid)
    text = (d / "flexarm_ctrl.c").read_text() + (d / "flexarm_ctrl.h").read_text()
    for word in ("malloc", "calloc", "realloc", "free(", "stdlib.h", "casadi_mem", "static double"):
        assert word not in text, word
    assert "#include <math.h>" in text and text.count("#include <") == 1
    warnings = compile_c([d / "main.c", d / "flexarm_ctrl.c"], d / "demo",
                         flags=(*STRICT_FLAGS, "-Werror"))
    assert warnings.strip() == ""
    out = subprocess.run([str(d / "demo")], capture_output=True, text=True, check=True).stdout
    lines = out.strip().splitlines()
    assert lines[0].startswith(f"flexarm case {cid} controller") and len(lines) == 6
    assert all(" rc = 0 " in ln for ln in lines[1:])


def test_every_case_renders_and_passes_the_strict_compiler(tmp_path):
    """Every case id exports; each source passes the strict flags' checks (-fsyntax-only)."""
    import os
    import shlex
    procs = []
    for cid in all_cases():
        texts = render(export_spec(cid))
        assert f'#define FLEXARM_CTRL_CASE "{cid}"' in texts["flexarm_ctrl.h"]
        d = tmp_path / cid
        write_export(texts, d)
        cmd = [*shlex.split(os.environ.get("CC", "cc")), *STRICT_FLAGS, "-Werror",
               "-fsyntax-only", str(d / "flexarm_ctrl.c")]
        procs.append((cid, subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)))
    for cid, proc in procs:
        err = proc.communicate()[1]
        assert proc.returncode == 0 and not err.strip(), (cid, err)


def test_default_params_in_c_are_the_design(exported):
    for cid in ("3E", "5C"):
        spec, _, so = exported(cid)
        c = CController(spec, so)
        for name, _, shape, _ in spec.params:
            np.testing.assert_array_equal(c.param(name).reshape(shape),
                                          np.asarray(spec.defaults[name]).reshape(shape), name)


def test_reference_rhs_is_command_py_bit_for_bit():
    rng = np.random.default_rng(7)
    for cid, gen in (("3F", CommandGenerator(poles=all_cases()["3F"].command_poles)),
                     ("5A", ReferenceModel())):
        ref = ReferenceController(export_spec(cid))
        c, ts = ca.SX.sym("c", 6), ca.SX.sym("ts", 2)
        f = ca.Function("f", [c, ts], [gen.derivative(c, ts)])
        for _ in range(20):
            cv = rng.normal(size=6)
            np.testing.assert_array_equal(ref.rhs(cv),
                                          np.asarray(f(cv, ref.p["theta_star"])).ravel())


def test_exported_law_is_the_loop_law():
    """The exported chapter-3 law at the stabiliser's state is inverse_loop's output u."""
    from flexarm_runtime.loops import inverse_loop
    from flexarm_runtime.model import load_model
    spec = export_spec("3B")
    model = load_model(2)
    loop = inverse_loop(model, tuple(spec.case.command_poles), False, False)
    d = spec.defaults
    rng = np.random.default_rng(3)
    for s_on in (0.0, 1.0):
        P = loop.params.pack(p_plant=d["p_inv"], p_inv=d["p_inv"], theta_star=d["theta_star"],
                             G0=d["G0"], G1=d["G1"], G2=d["G2"], F=d["F"], q_star=d["q_star"],
                             s=s_on)
        X = rng.normal(scale=0.2, size=(5, loop.state.size))
        want = loop.loop.evaluate_outputs(X.T, P)["u"]
        for xl, w in zip(X, want):
            got = spec.laws["law"](xl[:12], xl[12:18], xl[18:20], s_on, d["p_inv"],
                                   d["theta_star"], d["G0"], d["G1"], d["G2"], d["F"].T,
                                   d["q_star"])
            np.testing.assert_allclose(np.ravel(got.full()), w, rtol=1e-12, atol=1e-12)


def test_3B_step_for_step_on_the_simulated_trajectory(exported):
    """States of simulate('3B') on its 1 ms grid drive C and reference: same torques to 1e-12,
    the same switching step, and simulate's own torques to 1e-8 of their peak."""
    from flexarm_runtime.simulate import simulate
    spec, _, so = exported("3B", 1000.0)
    r = simulate("3B", t_end=3.0)
    tr = r.trajectory
    grid = np.isclose(tr.t / 1e-3, np.round(tr.t / 1e-3), atol=1e-6, rtol=0)
    first = np.concatenate([[True], np.diff(tr.t) > 0])       # at the switch keep the 'off' row
    keep = grid & first
    X = np.hstack([tr.z, tr.zd])[keep]
    c, ref = CController(spec, so), ReferenceController(spec)
    u_c, u_r, sw = [], [], []
    for x, t in zip(X, tr.t[keep]):
        (kc, uc), (kr, ur) = c.step(x, t), ref.step(x, t)
        assert kc == kr == CODES["OK"]
        u_c.append(uc)
        u_r.append(ur)
        sw.append((c.state.switched, ref.mem["switched"]))
    u_c, u_r, sw = np.array(u_c), np.array(u_r), np.array(sw)
    assert _agree(u_r, u_c), np.max(np.abs(u_c - u_r))
    np.testing.assert_array_equal(sw[:, 0], sw[:, 1])
    t_on = tr.t[keep][np.argmax(sw[:, 0])]
    assert r.metrics["t_switch"] <= t_on < r.metrics["t_switch"] + 2e-3
    # the discrete memory (RK4 command, trapezoid w) tracks the continuous loop's: fed the
    # simulated states, the export gives simulate's torques (measured: 5e-10 of the peak)
    u_sim = tr.u[keep]
    err = np.abs(u_r - u_sim) / np.abs(u_sim).max(axis=0)
    assert err.max() < 1e-8, err.max()


def test_closed_loop_lockstep_3B_and_5A(exported):
    """The exported controllers in closed loop (the reference's torque drives the plant)."""
    spec, _, so = exported("3B", 10000.0)
    t, X, u_r, u_c, codes, sw = lockstep(spec, CController(spec, so), ReferenceController(spec),
                                         1e-4, 0.3)
    assert len(t) == 3001 and np.all(codes == 0) and _agree(u_r, u_c)
    # chapter 5 at 200 kHz with the switch moved to 20 ms: adaptive phase, switch, u* - F dx
    spec, _, so = exported("5A", 200000.0)
    over = {"switch_time": 0.02}
    t, X, u_r, u_c, codes, sw = lockstep(spec, CController(spec, so, over),
                                         ReferenceController(spec, over), 5e-6, 0.04)
    assert len(t) == 8001 and np.all(codes == 0)
    assert _agree(u_r, u_c), np.max(np.abs(u_c - u_r))
    np.testing.assert_array_equal(sw[:, 0], sw[:, 1])
    assert not sw[t < 0.02 - 1e-9, 1].any() and sw[t >= 0.02 + 1e-9, 1].all()
    assert np.abs(u_r[t < 0.02]).max() > 1.0          # the adaptive law acted


@pytest.mark.parametrize("cid", ["3A", "3D", "4A", "5A0"])
def test_short_lockstep_other_controllers(exported, cid):
    """Stabiliser off (3A), payload inversion (3D), simplified law (4A), stabiliser alone (5A0)."""
    spec, _, so = exported(cid, 10000.0)
    t, X, u_r, u_c, codes, sw = lockstep(spec, CController(spec, so), ReferenceController(spec),
                                         1e-4, 0.05)
    assert len(t) == 501 and np.all(codes == 0) and _agree(u_r, u_c)
    assert np.abs(u_r).max() > 0.01
    np.testing.assert_array_equal(sw[:, 0], sw[:, 1])
    assert sw[:, 1].all() == (cid == "5A0")


def test_adaptive_step_matches_sampled_loop(exported):
    """Chapter 5: fed the sampled loop's states, the export gives sampled.py's torques."""
    from flexarm_runtime.controllers import AdaptiveDesign
    from flexarm_runtime.model import load_model
    from flexarm_runtime.sampled import adaptive_loop
    spec, _, so = exported("5A", 200000.0)
    T = 5e-6
    loop = adaptive_loop(load_model(2), ReferenceModel(), AdaptiveDesign(), T, record_every=T)
    S = loop.state
    x = S.pack(z=np.zeros(6), zd=np.zeros(6), c=np.zeros(6), beta=spec.defaults["beta0"],
               eps=spec.defaults["eps0"], u_max=np.zeros(2), thd_max=np.zeros(2),
               tip_max=np.zeros(2), err_max=np.zeros(2))
    P = loop.params.pack(p_plant=_plant_vector("5A"), theta_star=spec.defaults["theta_star"])
    c, ref = CController(spec, so), ReferenceController(spec)
    for i in range(2000):
        u_loop = np.ravel(loop.record(x, P)[0].full())
        xs = np.concatenate([S.unpack(x, "z"), S.unpack(x, "zd")])
        (kc, uc), (kr, ur) = c.step(xs, i * T), ref.step(xs, i * T)
        assert kc == kr == 0 and _agree(ur, uc)
        np.testing.assert_allclose(ur, u_loop, rtol=1e-12, atol=1e-12)   # measured 6e-14 N m
        x = np.ravel(loop.macro(x, P).full())


def _plant_vector(cid):
    from flexarm_runtime.params import ArmParams
    return ArmParams.nominal().replace(**all_cases()[cid].plant).as_vector()


def test_refusals_and_flags_leave_memory_unchanged(exported):
    import ctypes
    spec, _, so = exported("3B", 1000.0)
    c, ref = CController(spec, so), ReferenceController(spec)
    x = np.full(spec.nx, 0.01)
    assert c.step(x, 0.0)[0] == ref.step(x, 0.0)[0] == CODES["OK"]
    assert c.step(x, 1e-3)[0] == ref.step(x, 1e-3)[0] == CODES["OK"]
    before = bytes(c.state)
    bad = x.copy()
    bad[3] = np.nan
    for xx, tt, code in ((bad, 2e-3, "BAD_STATE"), (x, 0.5e-3, "BAD_TIME"),
                         (x, float("inf"), "BAD_TIME")):
        kc, uc = c.step(xx, tt)
        kr, ur = ref.step(xx, tt)
        assert kc == kr == CODES[code] and not uc.any() and not ur.any()
        assert bytes(c.state) == before
    assert c._step(None, c._x.ctypes.data, 1.0, ctypes.byref(c.params),
                   c._u.ctypes.data) == CODES["BAD_ARG"]
    assert c._step(ctypes.byref(c.state), c._x.ctypes.data, 1.0, ctypes.byref(c.params),
                   None) == CODES["BAD_ARG"]
    # a step longer than 2 / rate still gives the torque, flagged
    (kc, uc), (kr, ur) = c.step(x, 1e-3 + 0.01), ref.step(x, 1e-3 + 0.01)
    assert kc == kr == CODES["LONG_STEP"] and _agree(ur, uc) and np.abs(uc).max() > 0


def test_cli_export_controller(tmp_path, capsys):
    assert main(["export-controller", "3b", "--out", str(tmp_path / "c")]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["flexarm_ctrl.c",
                                                                 "flexarm_ctrl.h", "main.c"]
    assert "wrote" in capsys.readouterr().out
    (tmp_path / "f").write_text("x")
    for argv in (["export-controller", "9Z", "--out", str(tmp_path / "d")],
                 ["export-controller", "3B", "--out", str(tmp_path / "f")],
                 ["export-controller", "3B", "--out", str(tmp_path / "d"), "--rate", "0"],
                 ["export-controller", "3B"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and "\n" not in err
    assert not (tmp_path / "d").exists()
