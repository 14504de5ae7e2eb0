"""Rows 4-8 of the suite: closed-loop 3B vs SciPy, CLI process times, reproduce, control steps,
simulation time against n.  Imported by ``run.py`` (registration order = table order)."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from harness import REPO, Context, Figure, fit_power, interleaved, median, register, run_python

VENV_BIN = Path(sys.executable).parent
FLEXARM = str(VENV_BIN / "flexarm")


def _lambdified(ctx):
    """run.py's SymPy lambdify of D, h, dV/dz (run.py is __main__ when run as a script)."""
    main = sys.modules.get("__main__")
    fn = getattr(main, "_lambdified", None)
    if fn is None:
        import run
        fn = run._lambdified
    return fn(ctx)


# --- closed loop 3B ---------------------------------------------------------------------

@register("closed loop 3B vs solve_ivp")
def closed_loop_3b(ctx: Context) -> list[Figure]:
    from closed_loop import METHOD, ours_integration_only, plain_loop
    from flexarm_runtime.simulate import simulate
    model = ctx.model(2)
    lam = _lambdified(ctx)
    T = 10.0
    t_base = 1.0 if ctx.quick else T
    simulate("3B")                                   # warm-up: build, compile, caches
    integ = ours_integration_only(model)
    integ()
    base = plain_loop(lam, model)

    # Fairness check: same final state.
    x_ours, tsw_ours = integ()
    res = simulate("3B")
    th_sim = res.trajectory.z[-1, :2]
    if t_base < T:
        x_ours_b, _ = ours_integration_only(model, t_end=t_base)()
    else:
        x_ours_b = x_ours

    n_rounds = 1 if ctx.quick else 3
    per_round = 3 if ctx.quick else 5
    sim_t, int_t, base_t, base_info = [], [], [], None
    x_base = tsw_base = None
    for _ in range(n_rounds):
        for _ in range(per_round):
            t0 = time.perf_counter(); simulate("3B"); sim_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter(); integ(); int_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        x_base, tsw_base, base_info = base.run(t_base)
        base_t.append(time.perf_counter() - t0)
        ctx.log(f"baseline solve_ivp {METHOD} {t_base:g} s arm time: {base_t[-1]:.1f} s "
                f"({base_info['nfev']} RHS calls)")
    dtheta = float(np.max(np.abs(x_base[:2] - x_ours_b[:2])))
    dsim = float(np.max(np.abs(th_sim - x_ours[:2])))
    scale = T / t_base                       # baseline per arm-second x T in --quick
    b = median(base_t) * scale
    s, i = median(sim_t), median(int_t)
    per = f"baseline {t_base:g} s of arm time x{scale:g}" if scale != 1 else "baseline 10 s"
    note = (f"ours median of {len(sim_t)}, baseline median of {len(base_t)}, {per}; "
            f"solve_ivp {METHOD} rtol 1e-8 atol 1e-10, {base_info['nfev']} RHS calls")
    ctx.sections["Closed loop 3B: fairness check"] = "\n".join([
        f"- Baseline: scipy.integrate.solve_ivp, method {METHOD}, rtol 1e-8, atol 1e-10, over "
        "SymPy-lambdified D, h, dV/dz (numpy), numpy.linalg.solve per RHS call, inverse law + "
        "command generator (3.11) + stabiliser v = -F x_tilde switched on by a terminal event "
        "at N_s (|theta - theta*| <= 5 deg, |theta'| <= 3 deg/s); F from "
        "`_inverse_design(model, ArmParams.nominal(), 2.0, None)`.",
        f"- Baseline integrated {t_base:g} s of arm time: {base_info['nfev']} RHS calls, "
        f"{base_info['steps']} output points; switch at "
        f"{'%.6f s' % tsw_base if tsw_base is not None else 'none (not reached)'} "
        f"(ours: {tsw_ours:.6f} s).",
        f"- max |theta_base - theta_ours| at t = {t_base:g} s: {dtheta:.3g} rad "
        f"({np.degrees(dtheta):.3g} deg).",
        f"- simulate('3B') last grid sample vs run_continuous final state: {dsim:.3g} rad.",
        "- ours (CVODES) runs with rtol = atol = 1e-10 (ContinuousLoop defaults), tighter than "
        "the baseline's 1e-8 / 1e-10."
        + (" In --quick the baseline's 1 s (pre-switch: the cheaper part) is scaled x10, so "
           "its figure is a per-arm-second estimate." if scale != 1 else ""),
    ])
    return [
        Figure("case 3B, 10 s arm time: `simulate('3B')` (warm) vs solve_ivp + lambdify",
               s, b, "s", f"solve_ivp {METHOD}", ("<=", 0.020), note=note, samples=sim_t),
        Figure("case 3B: speed-up of `simulate('3B')` over the plain baseline", b / s, None, "x",
               "", (">=", 100.0), better="higher"),
        Figure("case 3B: `simulate` real-time factor (arm s per wall s)", T / s, None, "x",
               "", (">=", 500.0), better="higher"),
        Figure("case 3B, integration alone (the two `run_continuous` calls)", i, b, "s",
               f"solve_ivp {METHOD}", None, note=f"median of {len(int_t)}", samples=int_t),
        Figure(f"case 3B: max |theta_base - theta_ours| at t = {t_base:g} s", dtheta, None,
               "rad", "", ("<=", 1e-6), better=None),
    ]


# --- CLI processes ----------------------------------------------------------------------

def _proc(cmd: list[str]) -> tuple[float, str]:
    """Run cmd; return (wall s, stdout)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    out, err = p.communicate()
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {err[-2000:]}")
    return wall, out


def _peak_rss(cmd: list[str]) -> tuple[float, int]:
    """(wall s, max RSS kB) of cmd under /usr/bin/time -v, or via os.wait4 if absent.

    (RUSAGE_CHILDREN would be a running maximum over every child this process has waited
    for -- the derivation children included -- so it is not used.)"""
    if Path("/usr/bin/time").exists():
        t0 = time.perf_counter()
        p = subprocess.run(["/usr/bin/time", "-v", *cmd], cwd=REPO, capture_output=True,
                           text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {p.stderr[-2000:]}")
        for line in p.stderr.splitlines():
            if "Maximum resident set size" in line:
                return wall, int(line.split(":")[1])
        raise RuntimeError("no RSS line from /usr/bin/time -v")
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    return time.perf_counter() - t0, ru.ru_maxrss


_IMPORT_LOAD = ("import time; t=time.perf_counter(); from flexarm_runtime import load_model; "
                "load_model(2); print(time.perf_counter()-t)")


@register("CLI process times")
def cli_times(ctx: Context) -> list[Figure]:
    ctx.model(2)                           # committed model current (else simulate fails)
    py = sys.executable
    reps = 2 if ctx.quick else 5
    w, _ = _peak_rss([FLEXARM, "simulate", "3B", "--json"])    # warm the compile caches
    ctx.log(f"flexarm simulate 3B --json, warm-up run: {w:.1f} s")
    sim, rss, imp, imp_wall, empty = [], [], [], [], []
    for _ in range(reps):
        empty.append(_proc([py, "-c", "pass"])[0])
        w, kb = _peak_rss([FLEXARM, "simulate", "3B", "--json"])
        sim.append(w); rss.append(kb)
        w, out = _proc([py, "-c", _IMPORT_LOAD])
        imp.append(float(out.strip()))
        imp_wall.append(w)
    ctx.shared["simulate_3b_process"] = (sim, rss)
    base = median(empty)
    note = f"median of {reps}, warm compile cache"
    return [
        Figure("`flexarm simulate 3B --json` process wall time", median(sim), base, "s",
               "`python -c pass`", ("<=", 2.0), note=note, samples=sim),
        Figure("`from flexarm_runtime import load_model; load_model(2)` in-process time",
               median(imp), base, "s", "`python -c pass` wall", ("<=", 1.0),
               note=f"{note}; that process's wall {median(imp_wall):.2f} s", samples=imp),
    ]


@register("reproduce")
def reproduce(ctx: Context) -> list[Figure]:
    ctx.model(2)
    if "simulate_3b_process" not in ctx.shared:
        w, kb = _peak_rss([FLEXARM, "simulate", "3B", "--json"])
        ctx.shared["simulate_3b_process"] = ([w], [kb])
    sim, sim_rss = ctx.shared["simulate_3b_process"]
    if ctx.quick:
        w, rss = _peak_rss([FLEXARM, "simulate", "3A", "--json"])
        label, target = "QUICK: `flexarm simulate 3A --json` (stands in for reproduce)", None
        ws, rsss = [w], [rss]
    else:
        ws, rsss = [], []
        for i in range(2):              # the first run warms the loops' compile cache
            w, rss = _peak_rss([FLEXARM, "reproduce", "--json"])
            ctx.log(f"flexarm reproduce --json{' (warm-up)' if i == 0 else ''}: {w:.1f} s, "
                    f"{rss / 1024:.0f} MB peak")
            if i == 0:
                cold = (w, rss)
            else:
                ws.append(w); rsss.append(rss)
        label, target = "`flexarm reproduce --json` wall time", ("<=", 15.0)
    base = "`flexarm simulate 3B --json`"
    return [
        Figure(label, median(ws), median(sim), "s", base, target,
               note=(f"{len(ws)} timed run after a warm-up run of {cold[0]:.1f} s"
                     if not ctx.quick else "1 run"), samples=ws),
        Figure(label.replace(" wall time", "") + ": peak RSS (/usr/bin/time -v)",
               median(rsss) / 1024, median(sim_rss) / 1024, "MB", base, None),
    ]


# --- control steps ------------------------------------------------------------------------

@register("control step n=2")
def control_step(ctx: Context) -> list[Figure]:
    from control_step import LABELS, build_laws, compile_laws, op_counts, sample_inputs
    model = ctx.model(2)
    laws = build_laws(model)
    t0 = time.perf_counter()
    lib, text = compile_laws(laws, ctx.tmp / "control")
    ctx.log(f"control laws generated + compiled in {time.perf_counter() - t0:.1f} s "
            f"({len(text)} chars of C)")
    inputs = sample_inputs(model, laws, np.random.default_rng(20240603))
    figs, rows = [], []
    npts = 2000 if ctx.quick else 20000
    for name, (f, _, _) in laws.items():
        x, P = inputs[name]
        cf = lib[name]
        want = [np.asarray(v, dtype=float).ravel() for v in
                (f(x, P) if f.n_out() > 1 else [f(x, P)])]
        got = [np.ravel(v) for v in cf(x, P)]
        for a, b in zip(want, got):
            if not np.allclose(a, b, rtol=1e-12, atol=1e-12):
                raise AssertionError(f"compiled {name} disagrees with CasADi: {a} vs {b}")
        X = np.repeat(x[None], npts, axis=0)
        s = interleaved({"ours": lambda: cf(x, P), "casadi": lambda: f(x, P),
                         "batch": lambda: cf.batch(X, P)}, ctx.repeats, ctx.budget)
        us = median(s["ours"]) * 1e6
        c_us = median(s["batch"]) / npts * 1e6
        figs.append(Figure(f"control step n=2, {LABELS[name]}: compiled C via ctypes",
                           us, median(s["casadi"]) * 1e6, "us", "CasADi `f(x, P)`",
                           ("<=", 2.0), note=f"median of {ctx.repeats}; C alone "
                           f"{c_us * 1e3:.0f} ns/call (batch of {npts})",
                           samples=[v * 1e6 for v in s["ours"]]))
        rows.append((name, op_counts(f), c_us))
    lines = ["Operation counts of each law's SX algorithm (Function.instruction_id; "
             "mul includes sq/twice, add/sub includes neg, div includes inv; transcendental = "
             "sin, cos, sqrt, exp, pow ...), and the C time per call from a batch loop.", "",
             "| law | instructions | mul | add/sub | div | transcendental | flops | C ns/call |",
             "|---|---|---|---|---|---|---|---|"]
    for name, c, c_us in rows:
        lines.append(f"| {LABELS[name]} | {c['instructions']} | {c['mul']} | {c['add/sub']} | "
                     f"{c['div']} | {c['transcendental']} | {c['flops']} | {c_us * 1e3:.0f} |")
    full = dict((n, (c, t)) for n, c, t in rows)
    cf_, cs_ = full["inverse"][0], full["simplified"][0]
    lines += ["", f"Simplified vs complete inverse law: {cs_['flops']} vs {cf_['flops']} "
              f"arithmetic operations ({cs_['flops'] / cf_['flops']:.2f}x, i.e. "
              f"{100 * (1 - cs_['flops'] / cf_['flops']):.0f} % fewer; multiplications "
              f"{cs_['mul']} vs {cf_['mul']}), C time {full['simplified'][1] * 1e3:.0f} vs "
              f"{full['inverse'][1] * 1e3:.0f} ns/call.  The simplified law still needs the "
              "full D(z) factorisation (c2_simplified = theta rows of D^-1(-dV/dz)); it saves "
              "only h(z, zd)."]
    ctx.sections["Control laws: operation counts"] = "\n".join(lines)
    figs.append(Figure("simplified / complete inverse law: arithmetic operations",
                       cs_["flops"], cf_["flops"], "ops", "complete law", None, better="lower"))
    return figs


# --- simulation time against n ------------------------------------------------------------

@register("simulation time vs n")
def sim_vs_n(ctx: Context) -> list[Figure]:
    from closed_loop import ours_integration_only
    from flexarm_runtime.model import load_model
    # --quick runs the code path for n = 2 only (no derivation, no fit).
    ns = (2,) if ctx.quick else (1, 2, 3, 4)
    root = ctx.tmp / "derived_n"
    times, figs = {}, []
    for n in ns:
        if n == 2:
            model = ctx.model(2)
        else:
            run_python(["-m", "derive", "--n", str(n), "--out", str(root)])
            model = load_model(n, root)
        run = ours_integration_only(model)
        t0 = time.perf_counter(); run(); first = time.perf_counter() - t0   # builds integrators
        ts = []
        for _ in range(3):
            t0 = time.perf_counter(); x, tsw = run(); ts.append(time.perf_counter() - t0)
        times[n] = median(ts)
        ctx.log(f"3B integration n={n}: {times[n]:.2f} s (first call {first:.1f} s), "
                f"switch at {tsw}")
        figs.append(Figure(f"case 3B, 10 s, integration alone, n={n}", times[n], times[ns[0]],
                           "s", f"n={ns[0]}", None, better=None, note=f"median of 3; switch at "
                           f"{tsw:.4f} s" if tsw else "median of 3; no switch", samples=ts))
    if len(ns) < 3:
        ctx.sections["Simulation time vs n"] = "--quick: n = 2 only, not fitted (full run: n = 1..4)."
        return figs
    a, c, r2 = fit_power(list(times), list(times.values()))
    ctx.sections["Simulation time vs n"] = (
        f"Case 3B, 10 s of arm time, `run_continuous` calls only (warm integrators), n = 1..4: "
        f"t ~ {c:.3g} s * n^{a:.2f} (R^2 {r2:.3f}); "
        + ", ".join(f"n={n}: {t:.3f} s" for n, t in times.items()) + ".")
    return figs
