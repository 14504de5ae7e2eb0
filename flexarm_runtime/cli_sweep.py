"""Sweep commands of ``flexarm``: sweep, robustness."""
from __future__ import annotations

import json
import sys


from .cli_args import UsageError, _plant_for, _load_param_file, _check_t_end, _check_n, _check_workers, _progress_bar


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


def _sim_options(args, case=None) -> dict | None:
    """simulate() options a sweep passes to every point: t_end, basis, hardware when given."""
    opts = {}
    if case is not None:
        from .cli_hardware import hardware_from_args
        hw = hardware_from_args(args, case, 1e6)
        if hw is not None:
            opts["hardware"] = hw
    if args.t_end is not None:
        opts["t_end"] = args.t_end
    if args.basis != "clamped-free":
        opts["basis"] = args.basis
    return opts or None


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
                        options=_sim_options(args, case))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    plots = [] if res.interrupted else sweep_plots(res, res.param_columns[:len(varies)], out,
                                                   grid=args.samples is None)
    summary = {"case": case.id, "n": args.n, "basis": args.basis, "points": res.total, "computed": res.computed,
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
    from .hardware_sweep import HARDWARE_SETTINGS
    if any(v.partition("=")[0].strip() in HARDWARE_SETTINGS for v in args.vary or []):
        return _hardware_robustness(args, case)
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
                         simulate=not args.no_simulate, t_end=args.t_end, basis=args.basis)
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


def _hardware_robustness(args, case) -> int:
    """robustness over a hardware setting: simulated grid, then bisection to the limit."""
    import os
    from .cli_hardware import hardware_from_args
    from .hardware import Hardware
    from .hardware_sweep import hardware_limit
    import numpy as np
    if len(args.vary) != 1 or args.link:
        raise UsageError("robustness over a hardware setting takes exactly one --vary and no --link")
    name, _, rng = args.vary[0].partition("=")
    name = name.strip()
    try:
        start, stop, count = rng.split(":")
        values = np.linspace(float(start), float(stop), int(count))
    except ValueError:
        raise UsageError(f"--vary expects {name}=START:STOP:COUNT, got {args.vary[0]!r}") from None
    args.digital = True
    hw = hardware_from_args(args, case, 1e6) or Hardware()
    try:
        rep = hardware_limit(case.id, name, values, hw, n=args.n, t_end=args.t_end,
                             refine=args.refine, workers=args.workers or (os.cpu_count() or 1),
                             sim_options={"basis": args.basis} if args.basis != "clamped-free"
                             else None)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.out:
        from pathlib import Path
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        from .hardware_sweep import hardware_limit_figure
        (out / f"robustness-{case.id}-{name}.json").write_text(json.dumps(rep, indent=1))
        rep["table"] = str(out / f"robustness-{case.id}-{name}.json")
        rep["plot"] = str(hardware_limit_figure([rep], out / f"robustness-{case.id}-{name}.png"))
    if args.json:
        print(json.dumps(rep))
        return 0
    lim = rep["limit"]
    print(f"case {case.id}: {name} ({rep['unit']}) on {rep['hardware']}")
    print(f"  largest tolerated (bounded and settled): "
          + ("none on the grid" if lim is None else f"{lim:.4g} {rep['unit']}")
          + (f", fails at {rep['bracket'][1]:.4g}" if rep["bracket"] else ""))
    for r in rep["rows"]:
        state = r["outcome"] + (f", settled {r['t_settle']:.3f} s" if r["t_settle"] is not None
                                else (f" at {r['t_unbounded']:.3f} s" if r["t_unbounded"] else ", not settled"))
        print(f"    {r['value']:12.4g}  {state}")
    for key in ("table", "plot"):
        if rep.get(key):
            print(f"  wrote {rep[key]}")
    return 0
