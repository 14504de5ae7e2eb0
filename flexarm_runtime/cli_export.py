"""``flexarm export-controller CASE --out DIR``: a case's controller as standalone C99 (issue 7).

Writes ``flexarm_ctrl.h``, ``flexarm_ctrl.c`` and an example ``main.c`` (see
:mod:`.export_c`); bad input exits 2 with one line (:class:`.cli_args.UsageError`).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from .cli_args import UsageError, _check_n

__all__ = ["register"]


def _cmd_export(args) -> int:
    from .cases import all_cases
    from .export_c import render, write_export
    from .export_design import export_spec
    key = str(args.case).upper()
    if key not in all_cases():
        raise UsageError(f"unknown case {args.case!r}; allowed: {', '.join(all_cases())}")
    _check_n(args.n)
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise UsageError(f"--rate must be a positive frequency in Hz, got {args.rate}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a folder")
    spec = export_spec(key, n=args.n, rate=args.rate)
    texts = render(spec)
    try:
        paths = write_export(texts, out)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write ({exc.strerror or exc})") from None
    print(f"case {spec.case.id} controller ({spec.case.controller}, stabiliser "
          f"{spec.case.stabiliser}), n = {spec.n}, nominal rate {spec.rate:g} Hz")
    for p in paths:
        print(f"  wrote {p}")
    print(f"  build: cc -std=c99 -O2 {out / 'main.c'} {out / 'flexarm_ctrl.c'} -lm")
    return 0


def register(sub) -> None:
    """Add ``export-controller`` to the ``flexarm`` sub-command parser ``sub``."""
    e = sub.add_parser("export-controller", help="a case's controller as standalone C99",
                       description="Write the controller of a case (control law, switching "
                       "logic, stabiliser gains, command generator) as one standalone C99 file "
                       "and header with flexarm_ctrl_step(state, x, t, params, torque): no "
                       "CasADi runtime, no allocation, fixed-size arrays; plus an example "
                       "main.c. The step's discrete rule is documented in the header.",
                       epilog="example:\n  flexarm export-controller 3B --out ctrl/\n"
                       "  cc -std=c99 -O2 ctrl/main.c ctrl/flexarm_ctrl.c -lm -o demo && ./demo",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("case", help="case id, see `flexarm cases`")
    e.add_argument("--out", required=True, metavar="DIR", help="folder to write the files into")
    e.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    e.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="nominal step rate; steps longer than 2/rate are flagged (default "
                   "1e5 Hz for chapters 3-4, 1e6 Hz for chapter 5: slower holds destabilise "
                   "the arm, see docs/report_parts/export.md)")
    e.set_defaults(func=_cmd_export)
