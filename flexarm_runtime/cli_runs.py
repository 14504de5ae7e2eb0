"""Run commands of ``flexarm``: cases, simulate, reproduce, animate."""
from __future__ import annotations

import json
import sys

import numpy as np

from .cli_args import UsageError, case_setup, fmt_pair


def _cmd_cases(args) -> int:
    from .cases import all_cases
    cases = all_cases()
    if args.json:
        print(json.dumps({cid: {"title": c.title, "controller": c.controller,
                                "stabiliser": c.stabiliser} for cid, c in cases.items()}))
    else:
        for cid, c in cases.items():
            print(f"{cid:4s} {c.controller:10s} {c.title}")
    return 0


def _cmd_simulate(args) -> int:
    from .simulate import simulate
    from .cli_hardware import hardware_from_args
    case, plant, design = case_setup(args)
    hardware = hardware_from_args(args, case, args.sample_rate)
    run = dict(n=args.n, plant=plant, design_params=design, t_end=args.t_end,
               inversion_model=args.inversion_model, sample_rate=args.sample_rate,
               stabiliser_opts=(2.0, 2.0, args.stabiliser_method), basis=args.basis)
    result = simulate(case, hardware=hardware, **run)
    paths = {}
    if args.out:
        from .output import write_result
        paths = write_result(result, args.out)
        if hardware is not None and hardware.observer is not None:
            paths.update(_observer_figures(result, simulate(case, hardware=_full_state(hardware),
                                                            compare=False, **run), args.out))
        if result.stabiliser is not None:
            from pathlib import Path
            from .output import save_figure
            from .plots import pole_map
            d = result.stabiliser
            fig = pole_map(d.open_loop_poles, d.closed_loop_poles,
                           f"case {case.id}: stabiliser poles ({d.method}), open x, closed o")
            paths["poles"] = save_figure(fig, Path(args.out) / f"{case.id}-poles.png")
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    m = summary
    basis = "" if args.basis == "clamped-free" else f", {args.basis} basis"
    print(f"case {case.id} ({case.title}), n = {args.n}{basis}: {m['outcome']}"
          + (f" at t = {m['t_unbounded']} s" if m["outcome"] != "ok" else ""))
    print(f"  thd_m = {fmt_pair(m['thd_m'])} deg/s, u_m = {fmt_pair(m['u_m'])} N m, "
          f"ue_m = {fmt_pair(m['ue_m'])} cm, the_m = {fmt_pair(m['the_m'])} deg")
    sec = (lambda x: "-" if x is None else f"{x:.4f} s")
    print(f"  t_switch = {sec(m['t_switch'])}, t_settle = {sec(m['t_settle'])}, "
          f"wall {m['wall_s']:.2f} s")
    if "hardware" in m:
        print(f"  digital controller: {m['hardware']}")
    if m.get("estimation"):
        e = m["estimation"]
        print(f"  estimate error max: theta {fmt_pair(e['theta_err_max_deg'])} deg, "
              f"tip {fmt_pair(e['tip_err_max_cm'])} cm")
    if "complete" in m:
        c = m["complete"]
        print(f"  complete controller on the same case: {c['outcome']}, u_m = {fmt_pair(c['u_m'])} "
              f"N m, ue_m = {fmt_pair(c['ue_m'])} cm, the_m = {fmt_pair(c['the_m'])} deg")
    for kind, path in paths.items():
        print(f"  wrote {path}")
    return 0


def _full_state(hardware):
    """The same digital controller reading the exact state (the observer's yardstick)."""
    from dataclasses import replace
    from .sensors import Sensors
    return replace(hardware, observer=None, sensors=Sensors())


def _observer_figures(result, full_state, out) -> dict:
    """<CASE>-observer.png (estimation error), <CASE>-vs-full-state.png (overlay)."""
    from pathlib import Path
    from .output import save_figure
    from .plots import comparison_figure, estimation_figure
    cid = result.case.id
    return {"estimation": save_figure(estimation_figure(result), Path(out) / f"{cid}-observer.png"),
            "full_state": save_figure(comparison_figure(result, full_state, result.hardware.observer,
                                                        "full state"),
                                      Path(out) / f"{cid}-vs-full-state.png")}


def _cmd_reproduce(args) -> int:
    import os
    from .cases import all_cases
    from .report import extra_jobs, extras_report, markdown_report, run_jobs, write_report
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    failed = {}
    case_jobs = {cid: (cid, {}) for cid in all_cases()}
    jobs = {**case_jobs, **extra_jobs()}
    bar = None
    if not args.json and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), unit="run", file=sys.stderr)

    def progress(key):
        if bar is not None:
            bar.set_description(f"done {key}")
            bar.update(1)

    def on_error(key, exc):
        failed[key] = f"{type(exc).__name__}: {exc}"

    everything = run_jobs(jobs, workers=workers, progress=progress, on_error=on_error)
    if bar is not None:
        bar.close()
    results = {key: everything[key] for key in case_jobs}
    extras = {key: res for key, res in everything.items()
              if key not in case_jobs and not isinstance(res, Exception)}
    if args.out:
        from .output import write_result
        for cid, res in results.items():
            if not isinstance(res, Exception):
                write_result(res, args.out)
        for key, res in extras.items():
            write_result(res, args.out, stem=key.replace("/", "-"))
        write_report(results, args.out, extras)
    if args.json:
        print(json.dumps({"cases": {cid: (res.summary() if not isinstance(res, Exception)
                                          else {"case": cid, "error": failed[cid]})
                                    for cid, res in results.items()},
                          "extras": {key: res.summary() for key, res in extras.items()}}))
    else:
        print(markdown_report(results), end="")
        if extras:
            print("\nFurther runs (nominal-payload inversion; chapter 5 with the LQR stabiliser):")
            print(extras_report(extras), end="")
    if failed:
        print(f"error: {len(failed)} case(s) failed: " + "; ".join(f"{c}: {m}" for c, m in failed.items()),
              file=sys.stderr)
        return 1
    return 0


def _cmd_animate(args) -> int:
    from pathlib import Path
    from .simulate import simulate
    if not (np.isfinite(args.exaggerate) and args.exaggerate >= 0):
        raise UsageError(f"--exaggerate must be a finite number >= 0, got {args.exaggerate}")
    if not (np.isfinite(args.fps) and 0 < args.fps <= 100):
        raise UsageError(f"--fps must be in (0, 100] frames per second, got {args.fps}")
    out = Path(args.out)
    if out.suffix.lower() != ".gif":
        raise UsageError(f"--out must name a .gif file, got {args.out!r}")
    if out.is_dir():
        raise UsageError(f"--out {args.out!r} is a folder; give a file name ending in .gif")
    case, plant, design = case_setup(args)
    result = simulate(case, n=args.n, plant=plant, design_params=design, t_end=args.t_end,
                      compare=False, basis=args.basis)
    from .animate import write_animation
    path = write_animation(result, out, exaggerate=args.exaggerate, fps=args.fps)
    tr = result.trajectory
    print(f"case {case.id}: {result.metrics['outcome']}, {tr.t[-1] - tr.t[0]:.2f} s at {args.fps:g} "
          f"fps, deflections x{args.exaggerate:g}")
    print(f"wrote {path}")
    return 0
