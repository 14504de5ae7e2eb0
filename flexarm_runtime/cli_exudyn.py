"""``flexarm exudyn-check``: the assumed-mode model beside an Exudyn finite-element arm."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .cli_args import UsageError

__all__ = ["register"]


def _cmd_exudyn_check(args) -> int:
    from derive import MAX_MODES
    if not 1 <= args.n_max <= MAX_MODES:
        raise UsageError(f"--n-max must be between 1 and {MAX_MODES}, got {args.n_max}")
    if args.elements < 2:
        raise UsageError(f"--elements must be >= 2 per link, got {args.elements}")
    if args.release_elements < 2:
        raise UsageError(f"--release-elements must be >= 2 per link, got {args.release_elements}")
    if not (np.isfinite(args.t_end) and 0 < args.t_end <= 20):
        raise UsageError(f"--t-end must be in (0, 20] s, got {args.t_end}")
    try:
        from .exudyn_arm import require_exudyn
        require_exudyn()
    except ImportError as exc:
        raise UsageError(str(exc)) from None
    from .exudyn_check import format_check, plot_release, run_check
    out_dir = Path(args.out) if args.out else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    res = run_check(n_max=args.n_max, elements=args.elements, t_end=args.t_end,
                    release_elements=args.release_elements, release=not args.no_release,
                    basis=args.basis)
    figure = None
    if out_dir is not None and "release" in res:
        suffix = "" if res.get("basis", "clamped-free") == "clamped-free" else f"-{res['basis']}"
        figure = plot_release(res, out_dir / f"exudyn_release{suffix}.png")
    if args.json:
        print(json.dumps(_summary(res, figure)))
    else:
        print(format_check(res), end="")
        if figure:
            print(f"figure: {figure}")
    return 0


def _summary(res: dict, figure) -> dict:
    """The JSON output: tables and errors, without the sampled histories."""
    out = {k: v for k, v in res.items() if k != "release"}
    rel = res.get("release")
    if rel:
        out["release"] = {k: rel[k] for k in ("t_end", "elements", "dt", "windows")}
        for key in ("errors", "errors_lowpass"):
            out["release"][key] = {str(n): e for n, e in rel.get(key, {}).items()}
        for key in ("lowpass_hz", "exudyn_dt_errors", "exudyn_dt_errors_lowpass"):
            out["release"][key] = rel.get(key)
        out["release"]["energy_drift"] = {str(n): h["energy_drift"]
                                          for n, h in rel["ours"].items()}
    out["figure"] = figure
    return out


def register(sub) -> None:
    """Add the ``exudyn-check`` subcommand to the ``flexarm`` subparsers ``sub``."""
    from derive.basis import BASES, DEFAULT_BASIS
    e = sub.add_parser(
        "exudyn-check", help="assumed modes beside an Exudyn (ANCF) finite-element arm",
        description="Independent finite-element check with Exudyn (pip install exudyn): "
        "locked-joint frequencies at theta* = (90, 60) deg about the gravity-loaded static "
        "state for n = 1 .. N-MAX beside Exudyn's ANCF-cable arm (and at g = 0, with "
        "fem.py as a third model), the torque-free arm's elastic frequencies, and the "
        "release from the gravity-loaded state with both joints torque-free (tip "
        "deflections u_e1, u_e2 over --t-end, n = 2 and 4). Models for n other than 2 are "
        "derived into a temporary folder.",
        epilog="example: flexarm exudyn-check --n-max 5 --out docs/figures")
    e.add_argument("--n-max", type=int, default=5, help="largest n for the tables (default 5)")
    e.add_argument("--elements", type=int, default=16,
                   help="ANCF elements per link for the frequencies (default 16)")
    e.add_argument("--release-elements", type=int, default=8,
                   help="ANCF elements per link for the release run (default 8)")
    e.add_argument("--t-end", type=float, default=2.0, help="release duration, s (default 2)")
    e.add_argument("--basis", default=DEFAULT_BASIS, choices=BASES,
                   help=f"mode basis of our models (default {DEFAULT_BASIS})")
    e.add_argument("--no-release", action="store_true", help="frequency tables only")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--out", metavar="DIR", default=None,
                   help="write the release figure DIR/exudyn_release[-BASIS].png")
    e.set_defaults(func=_cmd_exudyn_check)
