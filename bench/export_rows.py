"""Rows 10-11: the exported embedded controller (issue 7, ``flexarm export-controller``).

* time per step of ``flexarm_ctrl_step`` measured by a compiled C timing loop
  (clock_gettime around N steps over a recorded closed-loop state sequence), loaded in
  this process, against same-process baselines: the Python reference step
  (``ReferenceController.step``) and the project's compiled CasADi code of the same
  law (``jit.native``, law only: one ctypes call, and per point of its C batch loop);
* stack use of one step: ``gcc -fstack-usage -fcallgraph-info=su`` summed over the
  call tree (worst path from flexarm_ctrl_step; libm callees listed, not counted),
  beside a painted-stack measurement (a thread on a 0xA5-painted stack runs the step;
  bytes touched minus those of an empty thread function), which includes libm.
"""
from __future__ import annotations

import ctypes
import re
import time
import timeit
from collections import defaultdict

import numpy as np

from harness import Context, Figure, median, register

_HARNESS = r"""
#define _POSIX_C_SOURCE 200112L
#include <pthread.h>
#include <string.h>
#include <time.h>
#include "flexarm_ctrl.h"

static flexarm_ctrl_state bench_s;
static flexarm_ctrl_params bench_p;

/* ns per step over reps passes of the n states X (row-major, NX each), t = k dt. */
double flexarm_bench_steps(int reps, int n, const double *X, double dt, int *bad)
{
    struct timespec a, b;
    double u[2], sink = 0.0;
    int r, i, k = 0;
    bench_p = flexarm_ctrl_default_params;
    flexarm_ctrl_init(&bench_s, &bench_p);
    *bad = 0;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (r = 0; r < reps; ++r)
        for (i = 0; i < n; ++i, ++k) {
            if (flexarm_ctrl_step(&bench_s, X + (long)i * FLEXARM_CTRL_NX, k * dt, &bench_p, u) < 0)
                ++*bad;
            sink += u[0];
        }
    clock_gettime(CLOCK_MONOTONIC, &b);
    if (sink != sink) ++*bad;
    return ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / k;
}

struct job { const double *x; double t; int rc; };

static void *run_step(void *arg)
{
    struct job *j = (struct job *)arg;
    double u[2];
    j->rc = flexarm_ctrl_step(&bench_s, j->x, 0.0, &bench_p, u);
    j->rc |= flexarm_ctrl_step(&bench_s, j->x, j->t, &bench_p, u);
    return 0;
}

static void *run_empty(void *arg) { ((struct job *)arg)->rc = 0; return 0; }

#define STACK_BYTES (1 << 20)
static unsigned char bench_stack[STACK_BYTES] __attribute__((aligned(4096)));

/* Bytes of a painted thread stack touched by two steps (empty != 0: by an empty function). */
long flexarm_bench_stack(const double *x, double t, int empty)
{
    pthread_attr_t attr;
    pthread_t th;
    struct job j;
    long i;
    j.x = x; j.t = t; j.rc = 0;
    bench_p = flexarm_ctrl_default_params;
    flexarm_ctrl_init(&bench_s, &bench_p);
    memset(bench_stack, 0xA5, STACK_BYTES);
    pthread_attr_init(&attr);
    if (pthread_attr_setstack(&attr, bench_stack, STACK_BYTES)) return -1;
    if (pthread_create(&th, &attr, empty ? run_empty : run_step, &j)) return -1;
    pthread_join(th, 0);
    pthread_attr_destroy(&attr);
    for (i = 0; i < STACK_BYTES && bench_stack[i] == 0xA5; ++i) {}
    return j.rc < 0 ? -1 : STACK_BYTES - i;
}
"""


def _stack_from_callgraph(ci_text: str, su_text: str, root: str = "flexarm_ctrl_step"):
    """(bytes on the worst path from root, external callees) from gcc's .ci and .su files."""
    own = {}
    for line in su_text.splitlines():
        parts = line.split("\t")
        own[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    edges, external = defaultdict(set), set()
    for src, dst in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', ci_text):
        edges[src.rsplit(":", 1)[-1]].add(dst.rsplit(":", 1)[-1])

    def worst(fn, seen=()):
        if fn not in own:
            external.add(fn)
            return 0
        if fn in seen:
            raise RuntimeError(f"recursion through {fn}: stack use unbounded")
        return own[fn] + max([worst(g, seen + (fn,)) for g in edges[fn]] or [0])

    return worst(root), sorted(external)


def _build(ctx: Context, cid: str, rate: float):
    from flexarm_runtime.export_c import compile_c, render, write_export
    from flexarm_runtime.export_design import export_spec
    spec = export_spec(cid, rate=rate)
    d = ctx.tmp / f"export_{cid}"
    write_export(render(spec), d)
    (d / "bench_harness.c").write_text(_HARNESS)
    t0 = time.perf_counter()
    so = d / "libbench.so"
    compile_c([d / "bench_harness.c", d / "flexarm_ctrl.c"], so, flags=("-std=c99", "-O2"),
              extra=("-fPIC", "-shared", "-pthread", f"-I{d}"))
    compile_c([d / "flexarm_ctrl.c"], d / "su.o", flags=("-std=c99", "-O2"),
              extra=("-c", "-fstack-usage", "-fcallgraph-info=su"))
    ctx.log(f"export {cid}: generated and compiled in {time.perf_counter() - t0:.1f} s")
    stack, ext = _stack_from_callgraph((d / "su.ci").read_text(), (d / "su.su").read_text())
    return spec, d, ctypes.CDLL(str(so)), stack, ext


def _states(spec, rate: float, n_states: int):
    """A closed-loop state sequence: the Python reference driving the plant (export_check)."""
    from flexarm_runtime.export_check import plant_step
    from flexarm_runtime.export_design import ReferenceController
    from flexarm_runtime.params import ArmParams
    ref = ReferenceController(spec)
    step = plant_step(spec.n, 1.0 / rate)
    p = ArmParams.nominal().replace(**spec.case.plant).as_vector()
    x, X = np.zeros(spec.nx), []
    for i in range(n_states):
        X.append(x.copy())
        x = step(x, ref.step(x, i / rate)[1], p)
    return np.array(X), ref


def _row(ctx: Context, cid: str, rate: float, label: str) -> list[Figure]:
    from flexarm_runtime.jit import native
    spec, d, lib, su_stack, external = _build(ctx, cid, rate)
    n_states = 200 if ctx.quick else 2000
    X, _ = _states(spec, rate, n_states)
    Xc = np.ascontiguousarray(X)
    lib.flexarm_bench_steps.restype = ctypes.c_double
    lib.flexarm_bench_steps.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                        ctypes.c_double, ctypes.POINTER(ctypes.c_int)]
    lib.flexarm_bench_stack.restype = ctypes.c_long
    lib.flexarm_bench_stack.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_int]
    bad = ctypes.c_int()
    reps = 100

    # baselines: the Python reference step, and the compiled CasADi law alone (ctypes)
    from flexarm_runtime.export_design import ReferenceController
    ref = ReferenceController(spec)
    law_name = "law" if "law" in spec.laws else ("adaptive" if "adaptive" in spec.laws else "stab")
    law = spec.laws[law_name]
    cf = native(law)
    ref.step(X[0], 0.0)
    law_args = [np.ascontiguousarray(ref._arg(nm, src, X[1]), float).ravel(order="F")
                for nm, src in spec.law_inputs[law_name]]
    state = {"i": 1}

    def py_step():
        i = state["i"]
        ref.step(X[i % n_states], i / rate)
        state["i"] = i + 1

    n_py = 100 if ctx.quick else 500
    n_cf = 2000 if ctx.quick else 20000
    batch_args = [np.repeat(a[None], n_states, axis=0) if nm != "x" else Xc
                  for a, (nm, _) in zip(law_args, spec.law_inputs[law_name])]
    c_ns, py_s, cf_s, batch_s = [], [], [], []
    lib.flexarm_bench_steps(reps, n_states, Xc.ctypes.data, 1.0 / rate, ctypes.byref(bad))  # warm
    for _ in range(ctx.repeats):
        c_ns.append(lib.flexarm_bench_steps(reps, n_states, Xc.ctypes.data, 1.0 / rate,
                                            ctypes.byref(bad)))
        if bad.value:
            raise AssertionError(f"{bad.value} steps of the exported {cid} controller failed")
        py_s.append(timeit.Timer(py_step).timeit(n_py) / n_py)
        cf_s.append(timeit.Timer(lambda: cf(*law_args)).timeit(n_cf) / n_cf)
        batch_s.append(timeit.Timer(lambda: cf.batch(*batch_args)).timeit(reps) / reps / n_states)
    us = median(c_ns) / 1e3
    x_mid = np.ascontiguousarray(X[n_states // 2])
    painted = lib.flexarm_bench_stack(x_mid.ctypes.data, 1.0 / rate, 0)
    empty = lib.flexarm_bench_stack(x_mid.ctypes.data, 1.0 / rate, 1)
    if painted < 0 or empty < 0:
        raise RuntimeError("stack painting failed (pthread_attr_setstack or the step)")
    ctx.log(f"export {cid}: {us * 1e3:.0f} ns/step; stack {su_stack} B (.su), painted "
            f"{painted - empty} B; external callees {external}")
    note = (f"median of {ctx.repeats}, best {min(c_ns) / 1e3:.3g} us; C loop of {reps} x "
            f"{n_states} closed-loop states at {rate:g} Hz")
    ext = ", ".join(external) or "none"
    return [
        Figure(f"exported C controller {label}: `flexarm_ctrl_step`, C timing loop", us,
               median(py_s) * 1e6, "us", "Python reference step (numpy + CasADi)",
               None, note=note, samples=[v / 1e3 for v in c_ns]),
        Figure(f"exported C controller {label}: step vs the compiled CasADi law alone", us,
               median(cf_s) * 1e6, "us", "`jit.native(law)` via ctypes (law only)", None,
               note=note),
        Figure(f"exported C controller {label}: step vs the same law in the project's C batch "
               "loop", us, median(batch_s) * 1e6, "us",
               "`jit.native(law).batch` per point (law only, no memory update)", None, note=note),
        Figure(f"exported C controller {label}: stack of one step, gcc -fstack-usage call tree",
               su_stack, painted - empty, "bytes", "painted thread stack (incl. libm)",
               None, better=None, note=f"-std=c99 -O2; not counted in .su: {ext}"),
    ]


@register("exported C controller")
def exported_controller(ctx: Context) -> list[Figure]:
    figs = _row(ctx, "3B", 10_000.0, "3B (inverse law + switched stabiliser)")
    if not ctx.quick:
        figs += _row(ctx, "5A", 1_000_000.0, "5A (adaptive law, before the switch)")
    return figs
