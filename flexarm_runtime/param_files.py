"""Parameter files: a flat TOML table of MODEL.md names, plain numbers in SI units.

::

    L1 = 1.6  # m
    m_p = 4.0  # kg
    ...

``format_params`` writes one ``name = value  # unit`` line per parameter, with
values written so that they read back exactly; ``load_params`` reads such a
file (missing names keep the values of ``base``, default the nominal arm) and
refuses unknown names, non-numbers, non-physical values and malformed TOML
with a :class:`ParamFileError` (a ValueError) naming the file and the key.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .params import PARAM_UNITS, ArmParams

__all__ = ["ParamFileError", "format_params", "parse_params", "load_params"]


class ParamFileError(ValueError):
    """A parameter file that cannot be used; the message names the file and the key."""


def format_params(p: ArmParams, header: str | None = None) -> str:
    """TOML text of ``p``: one ``name = value  # unit`` line per parameter, MODEL.md order."""
    lines = [f"# {line}" for line in (header or "").splitlines()]
    lines.append("# flexarm arm parameters: MODEL.md names, plain numbers in SI units")
    for name, value in p.as_dict().items():
        lines.append(f"{name} = {float(value)!r}  # {PARAM_UNITS[name]}")
    return "\n".join(lines) + "\n"


def parse_params(text: str, source: str = "<string>", base: ArmParams | None = None) -> ArmParams:
    """``base`` (default nominal) with the entries of the TOML ``text`` applied."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParamFileError(f"{source}: malformed TOML ({exc})") from None
    allowed = ArmParams.names()
    values = {}
    for key, value in table.items():
        if key not in allowed:
            raise ParamFileError(f"{source}: unknown parameter {key!r}; allowed: {', '.join(allowed)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            hint = (" (numbers are in SI units, write e.g. m_p = 4.0 for 4 kg, without a unit)"
                    if isinstance(value, str) else "")
            raise ParamFileError(f"{source}: parameter {key} must be a plain number in SI units "
                                 f"({PARAM_UNITS[key]}), got {value!r}{hint}")
        if not math.isfinite(value):
            raise ParamFileError(f"{source}: parameter {key} must be finite, got {value}")
        values[key] = float(value)
    try:
        return (base or ArmParams.nominal()).replace(**values)
    except ValueError as exc:
        raise ParamFileError(f"{source}: {exc}") from None


def load_params(path, base: ArmParams | None = None) -> ArmParams:
    """Read a parameter file (see the module docstring); ParamFileError on any problem."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ParamFileError(f"cannot read parameter file {path}: {reason}") from None
    return parse_params(text, str(path), base)
