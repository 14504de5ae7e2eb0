"""``python -m derive --n N [--basis B] [--out DIR]``: derive and write the generated model for N modes."""
from __future__ import annotations

import argparse
import sys
import time

from . import MAX_MODES
from .basis import BASES, DEFAULT_BASIS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__)
    ap.add_argument("--n", type=int, required=True, help=f"modes per link, 1..{MAX_MODES}")
    ap.add_argument("--basis", choices=BASES, default=DEFAULT_BASIS,
                    help="mode shapes: clamped-free (default, MODEL.md) or loaded (tip-loaded, "
                    "at the nominal arm); loaded writes <out>/n<N>-loaded")
    ap.add_argument("--out", default=None, help="root folder (default: the repository's generated/)")
    args = ap.parse_args(argv)
    if not 1 <= args.n <= MAX_MODES:
        print(f"error: --n must be between 1 and {MAX_MODES} (derivation time grows fast), "
              f"got {args.n}", file=sys.stderr)
        return 2
    from .codegen import derive_model
    t0 = time.perf_counter()
    path = derive_model(args.n, args.out, basis=args.basis)
    print(f"derived n={args.n} ({args.basis}) into {path} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
