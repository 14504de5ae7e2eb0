"""Compile a composed CasADi function (closed loop, sampled step) to C and load it back.

The C text's sha256 names the shared library (see :mod:`.build`), so a second
run with the same loop compiles nothing, and a changed loop never reuses a
stale library.  The same library serves two callers: CasADi (as an
``external``, e.g. inside CVODES) and NumPy (through ctypes, with a batch loop
over many points, see :class:`.compiled.CompiledFunction`).
"""
from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import casadi as ca

from derive.c_templates import batch_loop

from .build import cache_dir, compile_library
from .compiled import CompiledLibrary

__all__ = ["compiled", "native"]

_LIBS: dict = {}


def _library(f: ca.Function, with_jacobian: bool) -> Path:
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double",
                                         "casadi_int": "long long int"})
    gen.add(f)
    if with_jacobian:
        gen.add(f.jacobian())
    source = gen.dump() + batch_loop(name, f.n_in(), f.n_out())
    digest = hashlib.sha256(source.encode()).hexdigest()
    if digest not in _LIBS:
        src_dir = cache_dir() / "src"
        src_dir.mkdir(parents=True, exist_ok=True)
        path = src_dir / f"{name}_{digest[:16]}.c"
        if not path.exists():
            with tempfile.NamedTemporaryFile("w", dir=src_dir, suffix=".c", delete=False) as fh:
                fh.write(source)
            Path(fh.name).replace(path)
        _LIBS[digest] = compile_library(path, digest, f"loop_{name}")
    return _LIBS[digest]


def compiled(f: ca.Function, with_jacobian: bool = False) -> ca.Function:
    """``f`` as an external function from a compiled C library (same inputs and outputs).

    With ``with_jacobian`` the library also holds ``jac_<name>`` (CasADi's
    convention), so derivatives run compiled too; without, CasADi may form
    derivatives by finite differences (for CVODES with functional iteration,
    which asks for a Jacobian function at set-up but never calls it).
    """
    lib = _library(f, with_jacobian)
    return ca.external(f.name(), str(lib), {} if with_jacobian else {"enable_fd": True})


def native(f: ca.Function):
    """``f`` compiled and called through ctypes (:class:`.compiled.CompiledFunction`).

    Outputs must be dense; use ``.batch`` to evaluate many points in one call.
    """
    lib = _library(f, False)
    spec = {f.name(): {"inputs": [[f.name_in(i), f.size1_in(i), f.size2_in(i)]
                                  for i in range(f.n_in())],
                       "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)]
                                   for i in range(f.n_out())]}}
    return CompiledLibrary(lib, spec)[f.name()]
