"""Compile a composed CasADi function (closed loop, sampled step) to C and load it back.

The C text's sha256 names the shared library (see :mod:`.build`), so a second
run with the same loop compiles nothing, and a changed loop never reuses a
stale library.
"""
from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import casadi as ca

from .build import cache_dir, compile_library

__all__ = ["compiled"]

_LOADED: dict = {}


def compiled(f: ca.Function, with_jacobian: bool = False) -> ca.Function:
    """``f`` as an external function from a compiled C library (same inputs and outputs).

    With ``with_jacobian`` the library also holds ``jac_<name>`` (CasADi's
    convention), so derivatives run compiled too; without, CasADi may form
    derivatives by finite differences (for CVODES with functional iteration,
    which asks for a Jacobian function at set-up but never calls it).
    """
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double",
                                         "casadi_int": "long long int"})
    gen.add(f)
    if with_jacobian:
        gen.add(f.jacobian())
    source = gen.dump()
    digest = hashlib.sha256(source.encode()).hexdigest()
    if digest in _LOADED:
        return _LOADED[digest]
    src_dir = cache_dir() / "src"
    src_dir.mkdir(parents=True, exist_ok=True)
    path = src_dir / f"{name}_{digest[:16]}.c"
    if not path.exists():
        with tempfile.NamedTemporaryFile("w", dir=src_dir, suffix=".c", delete=False) as fh:
            fh.write(source)
        Path(fh.name).replace(path)
    lib = compile_library(path, digest, f"loop_{name}")
    ext = ca.external(name, str(lib), {} if with_jacobian else {"enable_fd": True})
    _LOADED[digest] = ext
    return ext
