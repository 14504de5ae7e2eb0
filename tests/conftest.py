"""Shared fixtures: the committed n=2 model, its SymPy equations, models derived for other n.

The compiled-library cache is left at its default (``$FLEXARM_CACHE_DIR`` or
``~/.cache/flexarm``): libraries are keyed by the C file's hash, so tests that
derive into temporary folders reuse them safely.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flexarm_runtime import ArmParams, load_model  # noqa: E402


@pytest.fixture(scope="session")
def model2():
    """The committed generated/n2 model."""
    return load_model(2)


@pytest.fixture(scope="session")
def nominal():
    return ArmParams.nominal()


class SympyN2:
    """Numeric evaluators (sympy.lambdify) of the n=2 SymPy equations and of their
    symbolic derivatives: the residual r = D zdd + h + dV/dz differentiated by SymPy."""

    def __init__(self):
        from derive.lagrange import ArmEquations

        eq = ArmEquations(2).form_equations()
        s = eq.symbols
        self.eq, self.k = eq, eq.k
        z, zd = sp.Matrix(s.z), sp.Matrix(s.zd)
        zdd = sp.Matrix(sp.symbols(f"zdd0:{eq.k}", real=True))
        residual = eq.mass_matrix * zdd + eq.h + eq.grad_V
        args = [list(s.z), list(s.zd), list(zdd), list(s.params)]
        self.residual_jacobians = sp.lambdify(
            args, [residual.jacobian(z), residual.jacobian(zd)], "numpy", cse=True)
        # Hessian of V straight from the potential (not through eq.grad_V / eq.hess_V).
        self.hessian_V = sp.lambdify([list(s.z), list(s.params)],
                                     sp.hessian(eq.potential, list(s.z)), "numpy", cse=True)
        self.terms = sp.lambdify(
            [list(s.z), list(s.zd), list(s.params)],
            [eq.mass_matrix, eq.h, eq.grad_V, eq.tip_deflection, eq.kinetic, eq.potential],
            "numpy", cse=True)

    def jacobians(self, z, zd, zdd, p):
        Jz, Jzd = self.residual_jacobians(z, zd, zdd, p)
        return np.array(Jz, dtype=float), np.array(Jzd, dtype=float)

    def hess_V(self, z, p):
        return np.array(self.hessian_V(z, p), dtype=float)

    def values(self, z, zd, p):
        D, h, gV, tip, K, V = self.terms(z, zd, p)
        return (np.array(D, dtype=float), np.array(h, dtype=float).ravel(),
                np.array(gV, dtype=float).ravel(), np.array(tip, dtype=float).ravel(),
                float(K), float(V))


@pytest.fixture(scope="session")
def sympy_n2():
    """SymPy n=2 equations with lambdified symbolic Jacobians (~10 s to build)."""
    return SympyN2()


@pytest.fixture(scope="session")
def derived_models(tmp_path_factory, model2):
    """Models for n = 1, 3, 4 derived into a temporary root, plus the committed n = 2.

    About 8 s of derivation and, with an empty library cache, about 8 s of compiling.
    """
    from derive.codegen import derive_model

    root = tmp_path_factory.mktemp("derived")
    models = {2: model2}
    for n in (1, 3, 4):
        derive_model(n, root=root)
        models[n] = load_model(n, root=root)
    return dict(sorted(models.items()))
