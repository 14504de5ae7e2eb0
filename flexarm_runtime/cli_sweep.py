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
