#!/usr/bin/env python
"""flexarm benchmark suite: ``make bench`` (``python bench/run.py [--quick]``).

Prints one Markdown table and writes ``bench/RESULTS.md`` (``--quick``, as CI
runs it, writes ``bench/RESULTS-quick.md`` instead so a quick run never
overwrites the full figures).  Each figure is a median of repeated runs beside a
baseline measured in the same process, with the ratio ours/baseline.

Rows are functions registered with :func:`harness.register`, run in order; to
add one (closed-loop simulation, controllers, ...) write a function
``row(ctx) -> list[Figure]`` below and decorate it -- see :mod:`harness`.

``--quick`` (< 90 s): derivation for n = 1..2 only, one sample each, fewer and
shorter repeats elsewhere; every row's code still runs.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent))

import numpy as np  # noqa: E402

from harness import (REPO, ROWS, Context, Figure, fit_power, interleaved, machine_info,  # noqa: E402
                     median, register, render_table, run_python)

# --- row 1: derivation, C size, compile time -------------------------------------------

_DERIVE_CHILD = """
import json, time
t = time.perf_counter()
from derive.codegen import render
source = render({n})[0]
seconds = time.perf_counter() - t
open({path!r}, "w").write(source)
print(json.dumps({{"seconds": seconds, "c_chars": len(source)}}))
"""

# Yardstick for the derivation times: the textbook rigid two-link arm with
# sympy.physics.mechanics (Lagrange's method, simplified M and forcing), timed
# the same way in a fresh process (imports included).  Dividing by it makes the
# derivation ratios comparable across machines and load.
_REFERENCE_CHILD = """
import time
t = time.perf_counter()
import sympy as sp
import sympy.physics.mechanics as me
q = me.dynamicsymbols("q1:3")
l1, l2, m1, m2, g = sp.symbols("l1 l2 m1 m2 g", positive=True)
N = me.ReferenceFrame("N")
A = N.orientnew("A", "Axis", [q[0], N.z])
B = A.orientnew("B", "Axis", [q[1], A.z])
O = me.Point("O"); O.set_vel(N, 0)
P1 = O.locatenew("P1", l1 * A.x); P1.v2pt_theory(O, N, A)
P2 = P1.locatenew("P2", l2 * B.x); P2.v2pt_theory(P1, N, B)
bodies = [me.Particle("p1", P1, m1), me.Particle("p2", P2, m2)]
for b in bodies:
    b.potential_energy = -b.mass * g * b.point.pos_from(O).dot(N.x)
lm = me.LagrangesMethod(me.Lagrangian(N, *bodies), q)
lm.form_lagranges_equations()
sp.simplify(lm.mass_matrix); sp.simplify(lm.forcing)
print(time.perf_counter() - t)
"""
_REFERENCE_LABEL = "ref: rigid 2-link, sympy.physics.mechanics"

#: Derivation targets (s) by n; other n are reported for information.
_DERIVE_TARGETS = {2: 20.0, 6: 120.0}


def _reference(ctx: Context) -> float:
    out, _ = run_python(["-c", _REFERENCE_CHILD])
    t = float(out.strip().splitlines()[-1])
    ctx.shared.setdefault("reference_s", []).append(t)
    return t


def _compile(source: Path, out: Path, flags) -> float:
    cc = shlex.split(os.environ.get("CC", "cc"))
    cmd = [*cc, *flags, "-o", str(out), str(source), "-lm"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return seconds


def _o0(flags) -> list[str]:
    out = [("-O0" if f.startswith("-O") else f) for f in flags]
    return out if "-O0" in out else ["-O0", *out]


@register("derivation")
def derivation(ctx: Context) -> list[Figure]:
    from derive import MAX_MODES
    from flexarm_runtime.build import CFLAGS

    ns = [1, 2] if ctx.quick else [1, 2, 3, 4, 5, 6]
    # Repeat the cheap n three times (median); n whose first run takes > 6 s run once.
    extra_if_below = None if ctx.quick else 6.0
    src_dir = ctx.tmp / "c"
    src_dir.mkdir()
    derive_t: dict[int, list[float]] = {}
    size: dict[int, int] = {}
    for n in ns:
        derive_t[n] = []
        while True:
            _reference(ctx)
            path = src_dir / f"flexarm_model_n{n}.c"
            out, _ = run_python(["-c", _DERIVE_CHILD.format(n=n, path=str(path))])
            rec = json.loads(out.strip().splitlines()[-1])
            derive_t[n].append(rec["seconds"])
            size[n] = rec["c_chars"]
            ctx.log(f"derive n={n}: {rec['seconds']:.2f} s, {rec['c_chars']} chars of C")
            if (extra_if_below is None or derive_t[n][0] > extra_if_below
                    or len(derive_t[n]) >= 3):
                break

    # Compile each source with the library's flags and, interleaved, with -O0.
    cc_t: dict[int, list[float]] = {}
    o0_t: dict[int, list[float]] = {}
    so_dir = ctx.tmp / "so"
    so_dir.mkdir()
    for n in ns:
        src = src_dir / f"flexarm_model_n{n}.c"
        cc_t[n], o0_t[n] = [], []
        while True:
            cc_t[n].append(_compile(src, so_dir / f"n{n}.so", CFLAGS))
            o0_t[n].append(_compile(src, so_dir / f"n{n}_O0.so", _o0(CFLAGS)))
            ctx.log(f"compile n={n}: {cc_t[n][-1]:.2f} s ({' '.join(CFLAGS)}), "
                    f"{o0_t[n][-1]:.2f} s (-O0)")
            if extra_if_below is None or cc_t[n][0] > extra_if_below or len(cc_t[n]) >= 3:
                break

    # End to end: what `make derive N=2` runs, into a scratch root (reused by ctx.model).
    e2e = []
    for _ in range(1 if ctx.quick else 3):
        _reference(ctx)
        _, wall = run_python(["-m", "derive", "--n", "2", "--out", str(ctx.tmp / "derived")])
        e2e.append(wall)
        ctx.log(f"python -m derive --n 2: {wall:.2f} s")

    ref = median(ctx.shared["reference_s"])
    figs = []
    for n in ns:
        t = _DERIVE_TARGETS.get(n)
        figs.append(Figure(f"derive n={n}: render({n}) wall time, fresh process", median(derive_t[n]),
                           ref, "s", _REFERENCE_LABEL, ("<=", t) if t else None, better=None,
                           note=f"{len(derive_t[n])} run{'s' if len(derive_t[n]) > 1 else ''}",
                           samples=derive_t[n]))
    for n in ns:
        figs.append(Figure(f"generated C size n={n}", size[n], size[ns[0]], "chars",
                           f"n={ns[0]}", None, better=None))
    for n in ns:
        figs.append(Figure(f"compile n={n} with CFLAGS `{' '.join(CFLAGS)}`", median(cc_t[n]),
                           median(o0_t[n]), "s", "same source, -O0", None, better=None,
                           note=f"{len(cc_t[n])} run{'s' if len(cc_t[n]) > 1 else ''}",
                           samples=cc_t[n]))
    figs.append(Figure("`python -m derive --n 2 --out tmp` (= make derive N=2) wall time",
                       median(e2e), ref, "s", _REFERENCE_LABEL, None, better=None,
                       note=f"{len(e2e)} run{'s' if len(e2e) > 1 else ''}", samples=e2e))

    # Growth fits on n = 2..6.
    fit_ns = [n for n in ns if n >= 2]
    lines = []
    if len(fit_ns) >= 3:
        lines += ["Least squares on log-log over n = %s: y ~ c n^a." % ", ".join(map(str, fit_ns)),
                  "", "| quantity | a | c | R^2 | fit at n=%d (MAX_MODES) |" % MAX_MODES,
                  "|---|---|---|---|---|"]
        for label, data, unit in (("derivation time", {n: median(derive_t[n]) for n in fit_ns}, "s"),
                                  ("generated C size", {n: size[n] for n in fit_ns}, "chars"),
                                  (f"compile time ({' '.join(CFLAGS)})",
                                   {n: median(cc_t[n]) for n in fit_ns}, "s")):
            a, c, r2 = fit_power(list(data), list(data.values()))
            at_max = c * MAX_MODES ** a
            shown = f"{at_max:.3g} s" if unit == "s" else f"{at_max / 1e6:.2f} M chars"
            lines.append(f"| {label} | {a:.2f} | {c:.3g} {unit} | {r2:.4f} | {shown} |")
        lines += ["", "Time per n (s): " + ", ".join(
            f"n={n}: derive {median(derive_t[n]):.2f}, compile {median(cc_t[n]):.2f}" for n in ns),
            "", f"Reference workload ({_REFERENCE_LABEL}) samples (s): "
            + ", ".join(f"{x:.2f}" for x in ctx.shared["reference_s"])]
    else:
        lines.append(f"Not fitted: the fit needs n = 2..6 and this run derived n = "
                     f"{', '.join(map(str, ns))} only (--quick).")
    ctx.sections["Growth fits"] = "\n".join(lines)
    return figs


# --- rows 2 and 3: D, h, dV/dz for n = 2 ----------------------------------------------

def _lambdified(ctx: Context):
    """SymPy lambdify (numpy) of D, h, dV/dz over (z, zd, p), built once per run."""
    if "lambdify" not in ctx.shared:
        import sympy as sp
        from derive.lagrange import ArmEquations
        t0 = time.perf_counter()
        eq = ArmEquations(2).form_equations()
        t1 = time.perf_counter()
        s = eq.symbols
        fn = sp.lambdify((s.z, s.zd, s.params), [eq.mass_matrix, eq.h, eq.grad_V], modules="numpy")
        t2 = time.perf_counter()
        ctx.notes.append(f"SymPy baseline for n=2: form_equations {t1 - t0:.2f} s, "
                         f"lambdify {t2 - t1:.2f} s (built once, not timed in the table).")
        ctx.shared["lambdify"] = fn
    return ctx.shared["lambdify"]


def _state(rng, size):
    return rng.uniform(-0.5, 0.5, size)


@register("dynamics_terms n=2, one call")
def one_call(ctx: Context) -> list[Figure]:
    from flexarm_runtime.params import ArmParams
    model = ctx.model(2)
    P = ArmParams.nominal()
    p = P.as_vector()
    rng = np.random.default_rng(20240601)
    z, zd = _state(rng, model.k), _state(rng, model.k)
    f = model.compiled("dynamics_terms")
    g = model.casadi_function("dynamics_terms")
    lam = _lambdified(ctx)

    # Same numbers from every path before any of them is timed.
    ref = f(z, zd, p)
    for label, got in (("casadi", [np.asarray(x) for x in g(z, zd, p)]),
                       ("lambdify", [np.asarray(x, dtype=float) for x in lam(z, zd, p)]),
                       ("public API", [model.mass_matrix(z, P), model.h(z, zd, P)[:, None],
                                       model.grad_V(z, P)[:, None]])):
        for a, b in zip(got, ref):
            if not np.allclose(np.reshape(a, b.shape), b, rtol=1e-9, atol=1e-9):
                raise AssertionError(f"{label} disagrees with the compiled dynamics_terms")

    candidates = {
        "compiled": lambda: f(z, zd, p),
        "casadi": lambda: g(z, zd, p),
        "lambdify": lambda: lam(z, zd, p),
        "api": lambda: (model.mass_matrix(z, P), model.h(z, zd, P), model.grad_V(z, P)),
    }
    s = interleaved(candidates, ctx.repeats, ctx.budget)
    us = {k: median(v) * 1e6 for k, v in s.items()}
    best = {k: min(v) * 1e6 for k, v in s.items()}
    reps = f"median of {ctx.repeats}, best {best['compiled']:.3g} us"
    return [
        Figure("D+h+dV/dz n=2, one call: `compiled('dynamics_terms')` vs CasADi call",
               us["compiled"], us["casadi"], "us", "`casadi_function(...)(z, zd, p)`",
               ("<=", 5.0), note=reps),
        Figure("D+h+dV/dz n=2, one call: `compiled('dynamics_terms')` vs SymPy lambdify",
               us["compiled"], us["lambdify"], "us", "lambdify, numpy", ("<=", 5.0), note=reps),
        Figure("D+h+dV/dz n=2, public API `mass_matrix`+`h`+`grad_V` (3 validated calls)",
               us["api"], us["lambdify"], "us", "lambdify, numpy", None,
               note=f"median of {ctx.repeats}, best {best['api']:.3g} us"),
    ]


@register("dynamics_terms n=2, batch")
def batch(ctx: Context) -> list[Figure]:
    from flexarm_runtime.params import ArmParams
    model = ctx.model(2)
    p = ArmParams.nominal().as_vector()
    n_pts = 100_000
    n_lam = 10_000 if ctx.quick else n_pts
    rng = np.random.default_rng(20240602)
    Z, ZD = _state(rng, (n_pts, model.k)), _state(rng, (n_pts, model.k))
    f = model.compiled("dynamics_terms")
    g = model.casadi_function("dynamics_terms")
    mapped = g.map(n_pts)
    lam = _lambdified(ctx)
    # lambdify vectorises over numpy arrays once p is broadcast too (some entries of D
    # depend on p only and would otherwise come out as scalars).
    Zl, ZDl = Z[:n_lam].T.copy(), ZD[:n_lam].T.copy()
    Pl = np.broadcast_to(p[:, None], (p.size, n_lam))

    ours = f.batch(Z, ZD, p)
    chk = slice(0, 500)
    base_c = mapped(Z.T, ZD.T, p)
    base_l = lam(Zl, ZDl, Pl)
    for i, name in enumerate(("D", "h", "grad_V")):
        got_c = np.asarray(base_c[i]).reshape(ours[i].shape[1], n_pts, ours[i].shape[2])
        got_c = got_c.transpose(1, 0, 2)
        got_l = np.moveaxis(np.asarray(base_l[i], dtype=float), -1, 0)
        if not (np.allclose(got_c[chk], ours[i][chk], rtol=1e-9, atol=1e-9)
                and np.allclose(got_l[chk], ours[i][chk], rtol=1e-9, atol=1e-8)):
            raise AssertionError(f"batched {name} disagrees between compiled, CasADi map, lambdify")
    del ours, base_c, base_l

    reps = 3 if ctx.quick else 5
    s = interleaved({"compiled": lambda: f.batch(Z, ZD, p),
                     "map": lambda: mapped(Z.T, ZD.T, p),
                     "lambdify": lambda: lam(Zl, ZDl, Pl)},
                    reps, ctx.budget, numbers={"map": 1, "lambdify": 1})
    rate = {"compiled": n_pts / median(s["compiled"]), "map": n_pts / median(s["map"]),
            "lambdify": n_lam / median(s["lambdify"])}

    # The same call with every result kept alive: each call writes fresh pages.
    kept, keep = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        keep.append(f.batch(Z, ZD, p))
        kept.append(time.perf_counter() - t0)
    del keep
    rate_kept = n_pts / median(kept)

    note = f"N={n_pts:.0e}, median of {reps}"
    return [
        Figure("D+h+dV/dz n=2, `compiled(...).batch(Z, ZD, p)` vs CasADi `f.map(N)`",
               rate["compiled"], rate["map"], "states/s", "`f.map(N)(Z.T, ZD.T, p)`",
               (">=", 1e6), better="higher", note=note),
        Figure("D+h+dV/dz n=2, `compiled(...).batch(Z, ZD, p)` vs SymPy lambdify",
               rate["compiled"], rate["lambdify"], "states/s",
               f"lambdify vectorised over N={n_lam:.0e}", (">=", 1e6), better="higher", note=note),
        Figure("same batch, all results kept alive (fresh output pages every call)",
               rate_kept, rate["compiled"], "states/s", "results freed between calls", None,
               better="higher", note=note),
    ]


# --- rows 4-8: closed loop, CLI, reproduce, control steps, simulation vs n (rows_more.py) --

import rows_more  # noqa: E402,F401  (registers its rows after the ones above)
import sweep_rows  # noqa: E402,F401  (row 9: sweep throughput)
import export_rows  # noqa: E402,F401  (exported C controller: us/step, stack)


# --- driver -----------------------------------------------------------------------------

def _write_results(path: Path, ctx: Context, figures, table: str, argv, wall: float,
                   failures: list[str]) -> None:
    info = machine_info()
    from flexarm_runtime.build import CFLAGS
    cmd = " ".join([".venv/bin/python", "bench/run.py", *argv])
    lines = [
        "# flexarm benchmarks" + (" (QUICK run)" if ctx.quick else ""), "",
        f"- Date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        f"- Machine: {info['nproc']} CPUs (nproc), {info['cpu']}; {info['platform']}",
        f"- Software: Python {info['python']}, numpy {info['numpy']}, sympy {info['sympy']}, "
        f"casadi {info['casadi']}, {info['cc']}; library CFLAGS `{' '.join(CFLAGS)}`",
        f"- Command: `{cmd}` (`make bench{' QUICK=1' if ctx.quick else ''}`), "
        f"total wall time {wall:.0f} s",
        f"- Load average (1 min) at start / end: {ctx.shared['load_start']:.2f} / "
        f"{os.getloadavg()[0]:.2f} -- other processes share this machine; absolute figures "
        "drift with load, the ratios much less.", "",
        "Every figure is a median of repeated runs; the baseline is measured in the same "
        "process (round-robin with ours for the per-call and batch rows), and "
        "ratio = ours / baseline, so it holds on a noisy machine.  Targets compare the "
        "absolute figure.  For derivation rows the baseline is a yardstick (a textbook "
        "SymPy derivation timed the same way), not a competitor.", "",
        table, "",
    ]
    for title, body in ctx.sections.items():
        lines += [f"## {title}", "", body, ""]
    if ctx.notes or failures:
        lines += ["## Notes", ""] + [f"- {x}" for x in failures + ctx.notes] + [""]
    path.write_text("\n".join(lines))


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog="bench/run.py", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="CI mode: < 90 s, n = 1..2 only")
    ap.add_argument("--out", type=Path, default=None,
                    help="results file (default bench/RESULTS.md, or bench/RESULTS-quick.md "
                         "with --quick)")
    ap.add_argument("--only", default=None, help="run only rows whose name contains this")
    args = ap.parse_args(argv)
    out = args.out or HERE / ("RESULTS-quick.md" if args.quick else "RESULTS.md")

    t0 = time.perf_counter()
    figures, failures = [], []
    with tempfile.TemporaryDirectory(prefix="flexarm-bench-") as tmp:
        ctx = Context(quick=args.quick, tmp=Path(tmp), repeats=3 if args.quick else 7,
                      budget=0.05 if args.quick else 0.2)
        ctx.shared["load_start"] = os.getloadavg()[0]
        for name, row in ROWS:
            if args.only and args.only not in name:
                continue
            ctx.log(f"row: {name}")
            t_row = time.perf_counter()
            try:
                figures += row(ctx)
            except Exception as exc:  # report and go on with the other rows
                failures.append(f"row '{name}' FAILED: {type(exc).__name__}: {exc}")
                ctx.log(failures[-1])
            ctx.log(f"row {name} done in {time.perf_counter() - t_row:.1f} s")
        wall = time.perf_counter() - t0
        table = render_table(figures)
        print(table)
        for title, body in ctx.sections.items():
            print(f"\n## {title}\n\n{body}")
        for line in failures:
            print(line, file=sys.stderr)
        _write_results(out, ctx, figures, table, argv, wall, failures)
    ctx.log(f"wrote {out} ({wall:.1f} s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
