"""``flexarm``: the command line (INTERFACE.md).

Bad input exits with status 2 and one line on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["main"]


class UsageError(Exception):
    """Bad input from the user: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as INTERFACE.md asks
        raise UsageError(f"{self.prog}: {message}")


def _cmd_derive(args) -> int:
    from derive import MAX_MODES
    if not 1 <= args.n <= MAX_MODES:
        raise UsageError(f"--n must be between 1 and {MAX_MODES} (derivation time grows "
                         f"about as n^1.4, see bench/RESULTS.md), got {args.n}")
    from derive.codegen import derive_model
    import time
    t0 = time.perf_counter()
    path = derive_model(args.n)
    print(f"derived n={args.n} into {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_frequencies(args) -> int:
    from . import ArmParams, load_model
    model = load_model(args.n)
    p = ArmParams.nominal()
    z_star, u_star = model.equilibrium(np.radians([90.0, 60.0]), p)
    freqs = model.locked_frequencies(z_star, p)
    out = {"n": args.n, "theta_star_deg": [90.0, 60.0], "u_star": u_star.tolist(),
           "tip_deflection_cm": (100 * model.tip_deflection(z_star, p)).tolist(),
           "locked_frequencies_rad_s": freqs.tolist()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"n = {args.n}: equilibrium at theta* = (90, 60) deg, nominal arm")
        print(f"  holding torque u* = ({u_star[0]:.2f}, {u_star[1]:.2f}) N m")
        print("  static tip deflection = (%.3f, %.3f) cm" % tuple(out["tip_deflection_cm"]))
        print("  locked-joint elastic frequencies: " + ", ".join(f"{w:.1f}" for w in freqs) + " rad/s")
    return 0


def _parse_sets(items) -> dict:
    from .params import ArmParams
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--set expects NAME=VALUE, got {item!r}")
        if name not in ArmParams.names():
            raise UsageError(f"--set: unknown parameter {name!r}; allowed: {', '.join(ArmParams.names())}")
        try:
            out[name] = float(value)
        except ValueError:
            raise UsageError(f"--set {name}: value must be a number, got {value!r}") from None
    return out


def _plant_for(case, sets, base=None):
    from .params import ArmParams
    return (base or ArmParams.nominal()).replace(**case.plant).replace(**sets)


def _load_param_file(path, option):
    """An ArmParams from a parameter file, or None; every problem is a one-line UsageError."""
    if path is None:
        return None
    from .param_files import ParamFileError, load_params
    try:
        return load_params(path)
    except ParamFileError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _check_t_end(t_end):
    if t_end is not None and not (np.isfinite(t_end) and t_end > 0):
        raise UsageError(f"--t-end must be a positive number of seconds, got {t_end}")


def _check_n(n):
    if n < 1:
        raise UsageError(f"--n must be >= 1, got {n}")


def _cmd_params(args) -> int:
    from .param_files import format_params
    from .params import ArmParams
    base = _load_param_file(args.params, "--params") or ArmParams.nominal()
    p = base.replace(**_parse_sets(args.set))
    text = format_params(p)
    if args.out:
        from .output import atomic_write
        print(f"wrote {atomic_write(args.out, text)}")
    else:
        print(text, end="")
    return 0


def _cmd_linearize(args) -> int:
    from . import load_model
    from .linearize import linear_report
    from .params import ArmParams
    _check_n(args.n)
    p = _load_param_file(args.params, "--params") or ArmParams.nominal()
    model = load_model(args.n)
    rep = linear_report(model, args.kind, p, closed_loop=args.closed_loop)
    if args.json:
        print(json.dumps(rep))
        return 0
    what = {"inverse": "inverse-controlled arm (3.23), tracking poles -10, -10+-10j",
            "plant": "plant with servo-compensator (5.22)"}[args.kind]
    print(f"linearised {what}, n = {args.n}, at theta* = (90, 60) deg")
    print(f"  A: {rep['A_shape'][0]} x {rep['A_shape'][1]}, B: {rep['B_shape'][0]} x "
          f"{rep['B_shape'][1]}; states: {', '.join(rep['states'])}")
    blocks = [("open loop", rep["open_loop"])]
    if args.closed_loop:
        cl = rep["closed_loop"]
        print(f"  stabiliser ({cl['method']}): F {rep['F_shape'][0]} x {rep['F_shape'][1]}, "
              f"max |F| = {np.max(np.abs(rep['F'])):.4g}")
        blocks.append(("closed loop A - B F", cl))
    for label, blk in blocks:
        print(f"  {label}:")
        print(f"    {'eigenvalue':>30s}  {'wn (rad/s)':>12s}  {'zeta':>9s}")
        for (re, im), wn, zeta in zip(blk["eigenvalues"], blk["wn"], blk["zeta"]):
            lam = f"{re:+12.5f} {'+' if im >= 0 else '-'} {abs(im):11.5f}j"
            zs = "-" if zeta is None else f"{zeta:.5f}"
            print(f"    {lam:>30s}  {wn:12.6g}  {zs:>9s}")
    return 0


def _cmd_animate(args) -> int:
    from pathlib import Path
    from .cases import get_case
    from .simulate import simulate
    case = get_case(args.case)
    _check_t_end(args.t_end)
    _check_n(args.n)
    if not (np.isfinite(args.exaggerate) and args.exaggerate >= 0):
        raise UsageError(f"--exaggerate must be a finite number >= 0, got {args.exaggerate}")
    if not (np.isfinite(args.fps) and 0 < args.fps <= 100):
        raise UsageError(f"--fps must be in (0, 100] frames per second, got {args.fps}")
    out = Path(args.out)
    if out.suffix.lower() != ".gif":
        raise UsageError(f"--out must name a .gif file, got {args.out!r}")
    if out.is_dir():
        raise UsageError(f"--out {args.out!r} is a folder; give a file name ending in .gif")
    base = _load_param_file(args.params, "--params")
    design = _load_param_file(args.design_params, "--design-params")
    plant = _plant_for(case, _parse_sets(args.set), base)
    result = simulate(case, n=args.n, plant=plant, design_params=design, t_end=args.t_end,
                      compare=False)
    from .animate import write_animation
    path = write_animation(result, out, exaggerate=args.exaggerate, fps=args.fps)
    tr = result.trajectory
    print(f"case {case.id}: {result.metrics['outcome']}, {tr.t[-1] - tr.t[0]:.2f} s at {args.fps:g} "
          f"fps, deflections x{args.exaggerate:g}")
    print(f"wrote {path}")
    return 0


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
    from .cases import get_case
    from .simulate import simulate
    case = get_case(args.case)
    _check_t_end(args.t_end)
    _check_n(args.n)
    base = _load_param_file(args.params, "--params")
    design = _load_param_file(args.design_params, "--design-params")
    plant = _plant_for(case, _parse_sets(args.set), base)
    result = simulate(case, n=args.n, plant=plant, design_params=design, t_end=args.t_end,
                      inversion_model=args.inversion_model, sample_rate=args.sample_rate,
                      stabiliser_opts=(2.0, 2.0, args.stabiliser_method))
    paths = {}
    if args.out:
        from .output import write_result
        paths = write_result(result, args.out)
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
    print(f"case {case.id} ({case.title}), n = {args.n}: {m['outcome']}"
          + (f" at t = {m['t_unbounded']} s" if m["outcome"] != "ok" else ""))
    print(f"  thd_m = {m['thd_m']} deg/s, u_m = {m['u_m']} N m, ue_m = {m['ue_m']} cm, "
          f"the_m = {m['the_m']} deg")
    print(f"  t_switch = {m['t_switch']} s, t_settle = {m['t_settle']} s, wall {m['wall_s']} s")
    if "complete" in m:
        c = m["complete"]
        print(f"  complete controller on the same case: {c['outcome']}, u_m = {c['u_m']} N m, "
              f"ue_m = {c['ue_m']} cm, the_m = {c['the_m']} deg")
    for kind, path in paths.items():
        print(f"  wrote {path}")
    return 0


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


def _sweep_inputs(args):
    """(varies, links) from --vary/--link; every problem is a one-line UsageError."""
    from .sweep import parse_link, parse_vary
    try:
        varies = [parse_vary(v, need_count=args.samples is None) for v in args.vary or []]
        links = [parse_link(ln) for ln in args.link or []]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not varies:
        raise UsageError("give at least one --vary NAME=START:STOP:COUNT")
    return varies, links


def _check_workers(workers):
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")


def _progress_bar(args, total_hint=None):
    """A tqdm bar on stderr (points done / total, ETA) on a terminal, else None."""
    if args.json or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total_hint, unit="point", file=sys.stderr)


def _cmd_sweep(args) -> int:
    from pathlib import Path
    from .cases import get_case
    from .sweep import make_points, run_sweep, sweep_plots
    case = get_case(args.case)
    _check_n(args.n)
    _check_workers(args.workers)
    _check_t_end(args.t_end)
    varies, links = _sweep_inputs(args)
    if args.samples is not None and args.samples < 1:
        raise UsageError(f"--samples must be >= 1, got {args.samples}")
    design = _load_param_file(args.design_params, "--design-params")
    base = _plant_for(case, {})
    try:
        _, points = make_points(varies, links, args.samples, args.seed, base)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    bar = _progress_bar(args, len(points))
    out = Path(args.out or f"out/sweep-{case.id}")
    try:
        res = run_sweep(case, varies, links, samples=args.samples, seed=args.seed, n=args.n,
                        base=base, design=design, out=out, workers=args.workers,
                        scheduler=args.scheduler, resume=args.resume,
                        progress=bar.update if bar is not None else None,
                        options={"t_end": args.t_end} if args.t_end is not None else None)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    plots = [] if res.interrupted else sweep_plots(res, res.param_columns[:len(varies)], out,
                                                   grid=args.samples is None)
    summary = {"case": case.id, "n": args.n, "points": res.total, "computed": res.computed,
               "skipped": res.skipped, "outcomes": res.outcomes(), "table": str(res.path),
               "plots": [str(p) for p in plots], "interrupted": res.interrupted,
               "wall_s": round(res.wall_s, 3)}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"case {case.id}: {len(res.rows)} of {res.total} points ({res.computed} run, "
              f"{res.skipped} from the existing table) in {res.wall_s:.1f} s; outcomes "
              + ", ".join(f"{k} {v}" for k, v in sorted(res.outcomes().items())))
        print(f"  wrote {res.path}")
        for p in plots:
            print(f"  wrote {p}")
    if res.interrupted:
        print(f"error: interrupted; kept {len(res.rows)} of {res.total} points in {res.path} "
              "(rerun with --resume)", file=sys.stderr)
        return 130
    return 0


def _cmd_robustness(args) -> int:
    from pathlib import Path
    from .cases import get_case
    from .robustness import robustness
    case = get_case(args.case)
    _check_n(args.n)
    _check_workers(args.workers)
    _check_t_end(args.t_end)
    args.samples = None
    varies, links = _sweep_inputs(args)
    if len(varies) != 1:
        raise UsageError("robustness takes exactly one --vary (use --link for tied parameters)")
    design = _load_param_file(args.design_params, "--design-params")
    bar = _progress_bar(args, varies[0].count if not args.no_simulate else None)
    out = Path(args.out or f"out/robustness-{case.id}")
    try:
        rep = robustness(case, varies[0], links, n=args.n, design=design, out=out,
                         workers=args.workers, scheduler=args.scheduler,
                         progress=bar.update if bar is not None else None,
                         simulate=not args.no_simulate, t_end=args.t_end)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(json.dumps(rep))
        return 130 if rep.get("interrupted") else 0
    name = rep["vary"]
    fmt = lambda iv: ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in iv) or "none"  # noqa: E731
    print(f"case {case.id}: design F on the plant over {name} ({len(rep['points'])} points)")
    print(f"  linearly stable (max Re < 0) on the grid: {fmt(rep['stable_intervals'])}"
          + (f"; zero crossings near {', '.join(f'{c:.4g}' for c in rep['zero_crossings'])}"
             if rep["zero_crossings"] else ""))
    if "captured_intervals" in rep:
        print(f"  simulated: bounded on {fmt(rep['captured_intervals'])}, settled on "
              f"{fmt(rep['settled_intervals'])}; linear verdict agrees with bounded at "
              f"{rep['agree']}, with settled at {rep['agree_settled']} of {rep['compared']} points")
    print(f"    {name:>10s}  {'max Re':>10s}  linear    simulated")
    for r in rep["points"]:
        sim = r.get("outcome") or "-"
        if r.get("outcome") == "ok":
            sim += ", settled" if r["settled"] else ", not settled"
        print(f"    {r[name]:10.4g}  {r['max_real']:10.4g}  {r['linear']:8s}  {sim}")
    for key in ("table", "sweep_table", "plot"):
        if rep.get(key):
            print(f"  wrote {rep[key]}")
    if rep.get("interrupted"):
        print("error: interrupted; the sweep table keeps the finished points (sweep --resume)",
              file=sys.stderr)
        return 130
    return 0


def _add_sweep_options(p, samples: bool):
    p.add_argument("case", help="case id, see `flexarm cases`")
    p.add_argument("--vary", action="append", metavar="NAME=START:STOP:COUNT",
                   help="plant parameter (MODEL.md name, SI units) and its grid"
                   + ("; repeatable (cartesian grid)" if samples else ""))
    p.add_argument("--link", action="append", metavar="NAME=EXPR",
                   help="tie a parameter to others, e.g. J_p=m_p/4 (numbers, names, + - * / **, "
                   "parentheses); repeatable")
    if samples:
        p.add_argument("--samples", type=int, default=None,
                       help="Monte-Carlo: N points uniform in the --vary ranges (COUNT optional)")
        p.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed (default 0)")
    p.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    p.add_argument("--t-end", type=float, default=None, help="simulated time, s (default the case's)")
    p.add_argument("--design-params", metavar="FILE.toml", default=None,
                   help="parameters of the arm the controller is designed for (default nominal)")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on an existing Dask distributed cluster, e.g. tcp://host:8786")
    p.add_argument("--json", action="store_true", help="print one JSON object (no progress bar)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="flexarm", description="Two-link elastic robot arm: model, controllers "
                 "and the cases of A. Das (1989).",
                 epilog="examples:\n  flexarm simulate 3B --out out/\n  flexarm linearize --closed-loop\n"
                 "  flexarm animate 3B --out arm.gif\n  flexarm sweep 3B --vary m_p=2:8:61 --link J_p=m_p/4\n  flexarm <command> --help   (each command's options)",
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("derive", help="derive the model for N modes and write generated/nN",
                       description="Derive the equations of motion with SymPy for N modes per "
                       "link and write the C code to generated/nN (what `make derive N=N` runs).",
                       epilog="example: flexarm derive --n 3")
    d.add_argument("--n", type=int, required=True, help="modes per link")
    d.set_defaults(func=_cmd_derive)
    f = sub.add_parser("frequencies", help="equilibrium and locked-joint frequencies at theta*",
                       description="Static equilibrium of the nominal arm at theta* = (90, 60) deg, "
                       "holding torque and locked-joint elastic frequencies.",
                       epilog="example: flexarm frequencies --n 2 --json")
    f.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.set_defaults(func=_cmd_frequencies)
    c = sub.add_parser("cases", help="list the thesis cases by id",
                       description="List the simulated cases of the thesis (3A ... 5C) with titles.",
                       epilog="example: flexarm cases")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_cmd_cases)
    s = sub.add_parser("simulate", help="simulate one case",
                       description="Simulate one thesis case by id and print its figures "
                       "(thd_m deg/s, u_m N m, ue_m cm, the_m deg, t_switch, t_settle).",
                       epilog="examples:\n  flexarm simulate 3C --set m_p=3.2 --out out/\n"
                       "  flexarm params > arm.toml; flexarm simulate 3B --params arm.toml "
                       "--design-params arm.toml",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("case", help="case id, see `flexarm cases`")
    s.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    s.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a plant parameter (MODEL.md name, SI units); repeatable")
    s.add_argument("--t-end", type=float, default=None, help="simulated time, s")
    s.add_argument("--inversion-model", choices=["plant", "nominal"], default="plant",
                   help="arm the inversion evaluates (MODEL.md; default plant)")
    s.add_argument("--sample-rate", type=float, default=1e6,
                   help="adaptive controller's zero-order-hold rate, Hz (chapter 5; default 1e6)")
    s.add_argument("--stabiliser-method", choices=["place", "lqr"], default="place",
                   help="chapter 5 stabiliser: pole shift -|Re|-2 (default) or the LQR fallback")
    s.add_argument("--params", metavar="FILE.toml", default=None,
                   help="plant parameters from a file (see `flexarm params`); the case's payload "
                   "and --set apply on top")
    s.add_argument("--design-params", metavar="FILE.toml", default=None,
                   help="parameters of the arm the controller is designed for (default nominal)")
    s.add_argument("--out", default=None,
                   help="write CSV, JSON, PNG and <CASE>-poles.png (stabiliser poles) into this folder")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=_cmd_simulate)
    r = sub.add_parser("reproduce", help="run every case, ours beside the thesis",
                       description="Run every thesis case and print the comparison table "
                       "(ours, thesis, ratio); --out also writes each case's files and reproduce.md.",
                       epilog="example: flexarm reproduce --out out/")
    r.add_argument("--out", default=None, help="folder for per-case files and reproduce.md")
    r.add_argument("--json", action="store_true", help="print one JSON object with a `cases` map")
    r.add_argument("--workers", type=int, default=None,
                   help="parallel processes (default: the number of cores)")
    r.set_defaults(func=_cmd_reproduce)
    pa = sub.add_parser("params", help="print the arm parameters as a TOML parameter file",
                        description="Print the nominal arm parameters (or those of --params with "
                        "--set on top) as TOML: one `name = value  # unit` line per parameter, "
                        "MODEL.md names, plain numbers in SI units. The output reads back "
                        "exactly with --params.",
                        epilog="example: flexarm params --set m_p=4.5 > heavy.toml")
    pa.add_argument("--params", metavar="FILE.toml", default=None, help="start from this file")
    pa.add_argument("--set", action="append", metavar="NAME=VALUE",
                    help="override a parameter (MODEL.md name, SI units); repeatable")
    pa.add_argument("--out", metavar="FILE.toml", default=None, help="write to this file instead")
    pa.set_defaults(func=_cmd_params)
    li = sub.add_parser("linearize", help="linear design model, eigenvalues and damping",
                        description="Linearise the arm at theta* = (90, 60) deg: the "
                        "inverse-controlled arm (3.23) or the plant with servo-compensator (5.22). "
                        "Prints the matrix sizes, eigenvalues, natural frequencies and damping "
                        "(control.damp) of the open loop and, with --closed-loop, of A - B F with "
                        "the thesis's stabiliser.",
                        epilog="example: flexarm linearize --kind plant --closed-loop --json")
    li.add_argument("--kind", choices=["inverse", "plant"], default="inverse",
                    help="inverse (3.23, default) or plant (5.22)")
    li.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    li.add_argument("--params", metavar="FILE.toml", default=None,
                    help="arm parameters from a file (default nominal)")
    li.add_argument("--closed-loop", action="store_true",
                    help="also design the stabiliser and report A - B F")
    li.add_argument("--json", action="store_true",
                    help="print one JSON object (matrices, eigenvalues as [re, im], wn, zeta)")
    li.set_defaults(func=_cmd_linearize)
    an = sub.add_parser("animate", help="animated GIF of the deformed arm in a case",
                        description="Simulate a case and write an animated GIF of the arm: links "
                        "drawn as deflected curves rebuilt from the modal coordinates, deflections "
                        "exaggerated by --exaggerate, motor and payload as markers, Y horizontal "
                        "and gravity (+X) pointing down.",
                        epilog="example: flexarm animate 3B --out arm.gif --exaggerate 20 --fps 15")
    an.add_argument("case", help="case id, see `flexarm cases`")
    an.add_argument("--out", required=True, metavar="FILE.gif", help="GIF file to write")
    an.add_argument("--exaggerate", type=float, default=10.0,
                    help="deflection exaggeration factor (default 10; 1 = true scale)")
    an.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    an.add_argument("--t-end", type=float, default=None, help="simulated time, s (default the case's)")
    an.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    an.add_argument("--set", action="append", metavar="NAME=VALUE",
                    help="override a plant parameter (MODEL.md name, SI units); repeatable")
    an.add_argument("--params", metavar="FILE.toml", default=None, help="plant parameters from a file")
    an.add_argument("--design-params", metavar="FILE.toml", default=None,
                    help="parameters the controller is designed for (default nominal)")
    an.set_defaults(func=_cmd_animate)
    sw = sub.add_parser("sweep", help="grid or Monte-Carlo sweep over plant parameters",
                        description="Simulate a case over a grid (cartesian product of the --vary "
                        "ranges) or a Monte-Carlo sample of plant parameters, the controller "
                        "designed for the nominal (or --design-params) arm. Writes "
                        "sweep-<CASE>.csv (point, parameters, INTERFACE.md metrics; rewritten "
                        "as points finish, Ctrl-C keeps them) and plots against the varied "
                        "parameter(s). Runs on a local process pool or, with --scheduler, on a "
                        "Dask distributed cluster.",
                        epilog="examples:\n  flexarm sweep 3B --vary m_p=2:8:61 --link J_p=m_p/4 "
                        "--out out/sweep\n  flexarm sweep 3B --vary m_p=2:8 --vary EI2=400:700 "
                        "--samples 200 --seed 1\n  flexarm sweep 3B --vary m_p=2:8:61 --link "
                        "J_p=m_p/4 --scheduler tcp://127.0.0.1:8786 --resume",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_sweep_options(sw, samples=True)
    sw.add_argument("--out", default=None, help="folder for the table and plots "
                    "(default out/sweep-<CASE>)")
    sw.add_argument("--resume", action="store_true",
                    help="keep the points already in the table (same index and values)")
    sw.set_defaults(func=_cmd_sweep)
    ro = sub.add_parser("robustness", help="linear stable range of a design beside simulation",
                        description="For each value of one plant parameter, the largest real "
                        "part of the eigenvalues of the closed loop linearised at the terminal "
                        "state (design F, plant model: (3.23) for chapters 3-4, (5.22) for "
                        "chapter 5), the interval where it is negative, and beside it the "
                        "sweep's simulated outcome on the same grid. Writes robustness-<CASE>.csv, "
                        "the sweep table and a plot.",
                        epilog="example:\n  flexarm robustness 3E --vary m_p=0.5:12:47 --link "
                        "J_p=m_p/4 --out out/robust",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_sweep_options(ro, samples=False)
    ro.add_argument("--out", default=None, help="folder for tables and plot "
                    "(default out/robustness-<CASE>)")
    ro.add_argument("--no-simulate", action="store_true",
                    help="linear verdicts only, no simulated sweep")
    ro.set_defaults(func=_cmd_robustness)
    return ap


def main(argv=None) -> int:
    from .model import StaleModelError
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, StaleModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. an output folder that cannot be written
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
