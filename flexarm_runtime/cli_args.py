"""Shared pieces of the command line: the one-line usage error, argument checks, parameter sets."""
from __future__ import annotations

import argparse
import sys

import numpy as np


class UsageError(Exception):
    """Bad input from the user: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as INTERFACE.md asks
        raise UsageError(f"{self.prog}: {message}")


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


def _check_workers(workers):
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")


def _progress_bar(args, total_hint=None):
    """A tqdm bar on stderr (points done / total, ETA) on a terminal, else None."""
    if args.json or not sys.stderr.isatty():
        return None
    from tqdm import tqdm
    return tqdm(total=total_hint, unit="point", file=sys.stderr)


def case_setup(args):
    """(case, plant, design) from a run command's CASE, --n, --t-end, --params, --design-params, --set.

    The plant is --params (default nominal) with the case's payload, then --set, on top.
    """
    from .cases import get_case
    case = get_case(args.case)
    _check_t_end(args.t_end)
    _check_n(args.n)
    base = _load_param_file(args.params, "--params")
    design = _load_param_file(args.design_params, "--design-params")
    return case, _plant_for(case, _parse_sets(args.set), base), design


def fmt_pair(values) -> str:
    """A figure pair for people: 4 significant digits (the JSON keeps 9)."""
    return "(" + ", ".join(f"{v:.4g}" for v in values) + ")"
