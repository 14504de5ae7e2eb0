"""``flexarm``: the command line (INTERFACE.md).

Bad input exits with status 2 and one line on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import sys


__all__ = ["main", "build_parser", "UsageError"]

from .cli_args import UsageError, _Parser
from .cli_model import _cmd_derive, _cmd_frequencies, _cmd_params, _cmd_linearize, _cmd_validate
from .cli_runs import _cmd_cases, _cmd_simulate, _cmd_reproduce, _cmd_animate
from .cli_sweep import _cmd_sweep, _cmd_robustness
from .cli_hardware import add_hardware_options
from . import cli_export
from . import cli_exudyn


BASES = ("clamped-free", "loaded")


def _add_basis_option(p):
    """--basis for a command that loads a derived model."""
    p.add_argument("--basis", choices=BASES, default="clamped-free",
                   help="mode-shape basis: clamped-free (default, the thesis's) or loaded "
                   "(tip-loaded modes; `flexarm derive --n N --basis loaded` first)")


def _add_case_options(p):
    """The options :func:`cli_args.case_setup` reads: CASE, --n, --t-end, --set, --params, --design-params;
    and --basis."""
    p.add_argument("case", help="case id, see `flexarm cases`")
    p.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    p.add_argument("--t-end", type=float, default=None, help="simulated time, s (default the case's)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a plant parameter (MODEL.md name, SI units); repeatable")
    p.add_argument("--params", metavar="FILE.toml", default=None,
                   help="plant parameters from a file (see `flexarm params`); the case's payload "
                   "and --set apply on top")
    p.add_argument("--design-params", metavar="FILE.toml", default=None,
                   help="parameters of the arm the controller is designed for (default nominal)")
    _add_basis_option(p)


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
    _add_basis_option(p)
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
                       epilog="examples:\n  flexarm derive --n 3\n  flexarm derive --n 2 --basis loaded",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("--n", type=int, required=True, help="modes per link")
    d.add_argument("--basis", choices=BASES, default="clamped-free",
                   help="mode-shapes: clamped-free (default, generated/nN) or loaded (tip-loaded "
                   "cantilever modes lumped at the nominal arm, generated/nN-loaded)")
    d.set_defaults(func=_cmd_derive)
    f = sub.add_parser("frequencies", help="equilibrium and locked-joint frequencies at theta*",
                       description="Static equilibrium of the nominal arm at theta* = (90, 60) deg, "
                       "holding torque and locked-joint elastic frequencies.",
                       epilog="example: flexarm frequencies --n 2 --json")
    f.add_argument("--n", type=int, default=2, help="modes per link (default 2)")
    _add_basis_option(f)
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
    _add_case_options(s)
    s.add_argument("--inversion-model", choices=["plant", "nominal"], default="plant",
                   help="arm the inversion evaluates (MODEL.md; default plant)")
    s.add_argument("--sample-rate", type=float, default=1e6,
                   help="adaptive controller's zero-order-hold rate, Hz (chapter 5; default 1e6)")
    s.add_argument("--stabiliser-method", choices=["place", "lqr"], default="place",
                   help="chapter 5 stabiliser: pole shift -|Re|-2 (default) or the LQR fallback")
    s.add_argument("--out", default=None,
                   help="write CSV, JSON, PNG and <CASE>-poles.png (stabiliser poles) into this folder")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    add_hardware_options(s)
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
    _add_basis_option(li)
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
    _add_case_options(an)
    an.add_argument("--out", required=True, metavar="FILE.gif", help="GIF file to write")
    an.add_argument("--exaggerate", type=float, default=10.0,
                    help="deflection exaggeration factor (default 10; 1 = true scale)")
    an.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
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
    add_hardware_options(sw)
    sw.set_defaults(func=_cmd_sweep)
    ro = sub.add_parser("robustness", help="linear stable range of a design beside simulation",
                        description="For each value of one plant parameter, the largest real "
                        "part of the eigenvalues of the closed loop linearised at the terminal "
                        "state (design F, plant model: (3.23) for chapters 3-4, (5.22) for "
                        "chapter 5), the interval where it is negative, and beside it the "
                        "sweep's simulated outcome on the same grid. Writes robustness-<CASE>.csv, "
                        "the sweep table and a plot.",
                        epilog="examples:\n  flexarm robustness 3E --vary m_p=0.5:12:47 --link "
                        "J_p=m_p/4 --out out/robust\n  flexarm robustness 3B --vary delay=0:2e-5:5 "
                        "--control-rate 1e5   (hardware settings: delay, motor_lag, control_rate, "
                        "noise_theta, noise_strain; simulated, with the largest tolerated value)",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_sweep_options(ro, samples=False)
    ro.add_argument("--out", default=None, help="folder for tables and plot "
                    "(default out/robustness-<CASE>)")
    ro.add_argument("--no-simulate", action="store_true",
                    help="linear verdicts only, no simulated sweep")
    ro.add_argument("--refine", type=int, default=5,
                    help="hardware settings: bisection steps past the grid (default 5)")
    add_hardware_options(ro)
    ro.set_defaults(func=_cmd_robustness)
    va = sub.add_parser("validate", help="assumed-mode frequencies beside a finite-element model",
                        description="Locked-joint natural frequencies at theta = (90, 60) deg: "
                        "the assumed-mode model for n = 1 .. N-MAX (or one --n) and each basis "
                        "beside a planar Euler-Bernoulli frame finite-element model of the same "
                        "arm (motor and payload as nodal masses and inertias), with relative "
                        "errors; writes a plot of the error against n. Gravity off by default; "
                        "--gravity on adds its geometric stiffness. Models not committed are "
                        "derived once into the cache (n = 6: about 10-20 s each).",
                        epilog="examples:\n  flexarm validate --n-max 4\n"
                        "  flexarm validate --n 2 --basis loaded --gravity on",
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    va.add_argument("--n", type=int, default=None, help="one n only (default: 1 .. N-MAX)")
    va.add_argument("--n-max", type=int, default=6, help="largest n (default 6)")
    va.add_argument("--basis", choices=["clamped-free", "loaded", "both"], default="both",
                    help="mode-shape basis (default both)")
    va.add_argument("--gravity", choices=["on", "off"], default="off",
                    help="gravity's geometric stiffness in both models (default off)")
    va.add_argument("--elements", type=int, default=80, help="elements per link (default 80)")
    va.add_argument("--out", metavar="FILE.png", default="out/validate_basis.png",
                    help="error-against-n plot (default out/validate_basis.png)")
    va.add_argument("--json", action="store_true", help="print one JSON list of rows")
    va.set_defaults(func=_cmd_validate)
    cli_export.register(sub)
    cli_exudyn.register(sub)
    return ap


def main(argv=None) -> int:
    from .model import StaleModelError
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, ValueError, StaleModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. an output folder that cannot be written
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
