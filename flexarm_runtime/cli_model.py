"""Model commands of ``flexarm``: derive, frequencies, params, linearize."""
from __future__ import annotations

import json

import numpy as np

from .cli_args import UsageError, _parse_sets, _load_param_file, _check_n


def _cmd_derive(args) -> int:
    from derive import MAX_MODES
    if not 1 <= args.n <= MAX_MODES:
        raise UsageError(f"--n must be between 1 and {MAX_MODES} (derivation time grows "
                         f"about as n^1.4, see bench/RESULTS.md), got {args.n}")
    from derive.codegen import derive_model
    import time
    t0 = time.perf_counter()
    path = derive_model(args.n, basis=args.basis)
    print(f"derived n={args.n} ({args.basis}) into {path} in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_frequencies(args) -> int:
    from . import ArmParams, load_model
    model = load_model(args.n, basis=args.basis)
    p = ArmParams.nominal()
    z_star, u_star = model.equilibrium(np.radians([90.0, 60.0]), p)
    freqs = model.locked_frequencies(z_star, p)
    out = {"n": args.n, "basis": args.basis, "theta_star_deg": [90.0, 60.0], "u_star": u_star.tolist(),
           "tip_deflection_cm": (100 * model.tip_deflection(z_star, p)).tolist(),
           "locked_frequencies_rad_s": freqs.tolist()}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"n = {args.n} ({args.basis} modes): equilibrium at theta* = (90, 60) deg, nominal arm")
        print(f"  holding torque u* = ({u_star[0]:.2f}, {u_star[1]:.2f}) N m")
        print("  static tip deflection = (%.3f, %.3f) cm" % tuple(out["tip_deflection_cm"]))
        print("  locked-joint elastic frequencies: " + ", ".join(f"{w:.1f}" for w in freqs) + " rad/s")
    return 0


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
    model = load_model(args.n, basis=args.basis)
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


def _cmd_validate(args) -> int:
    from .validate import format_table, plot_errors, validation_table
    if args.n_max < 1:
        raise UsageError(f"--n-max must be >= 1, got {args.n_max}")
    if args.n is not None:
        _check_n(args.n)
    if args.elements < 4:
        raise UsageError(f"--elements must be >= 4 per link, got {args.elements}")
    if not str(args.out).endswith(".png"):
        raise UsageError(f"--out must be a .png file, got {args.out!r}")
    ns = [args.n] if args.n is not None else range(1, args.n_max + 1)
    bases = ("clamped-free", "loaded") if args.basis == "both" else (args.basis,)
    rows = [r for b in bases for r in validation_table(ns=ns, elements=args.elements,
                                                        gravity=args.gravity == "on", basis=b)]
    path = plot_errors(rows, args.out)
    if args.json:
        print(json.dumps(rows))
    else:
        print(format_table(rows), end="")
        print(f"wrote {path}")
    return 0
