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
                         f"about as n^2; n={MAX_MODES} takes minutes), got {args.n}")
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


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="flexarm", description="Two-link elastic robot arm: model, controllers "
                 "and the cases of A. Das (1989).",
                 epilog="example: flexarm simulate 3B --out out/")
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


if __name__ == "__main__":
    sys.exit(main())
