"""Translate SymPy expressions into CasADi SX graphs.

A memoised walk over SymPy's expression DAG: a subexpression that SymPy shares
becomes one SX node, and CasADi's own common-subexpression elimination (the
``cse`` option of the functions in :mod:`derive.functions`) removes the rest.
Only the operations the arm's energies produce are supported; anything else
raises ``TypeError`` naming the SymPy class, so a new term cannot slip through
as a wrong value.
"""
from __future__ import annotations

import casadi as ca
import sympy as sp

__all__ = ["SympyToCasadi"]

_UNARY = {sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan, sp.exp: ca.exp,
          sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.sqrt: ca.sqrt}


class SympyToCasadi:
    """Convert SymPy expressions over given symbols into SX expressions.

    Parameters
    ----------
    mapping : dict[sympy.Symbol, casadi.SX]
        The SX scalar that stands for each free SymPy symbol.
    """

    def __init__(self, mapping: dict):
        self._memo: dict = dict(mapping)

    def __call__(self, expr) -> ca.SX:
        return self._convert(sp.sympify(expr))

    def matrix(self, m: sp.Matrix) -> ca.SX:
        """Convert a SymPy Matrix (or column) into an SX matrix of the same shape."""
        out = ca.SX(m.rows, m.cols)
        for i in range(m.rows):
            for j in range(m.cols):
                if m[i, j] != 0:
                    out[i, j] = self._convert(m[i, j])
        return out

    def _convert(self, e):
        hit = self._memo.get(e)
        if hit is not None:
            return hit
        if e.is_Symbol:
            raise KeyError(f"SymPy symbol {e} has no CasADi counterpart")
        if e.is_Number:
            out = ca.SX(float(e))
        elif e.is_Add:
            terms = [self._convert(a) for a in e.args]
            out = terms[0]
            for t in terms[1:]:
                out = out + t
        elif e.is_Mul:
            factors = [self._convert(a) for a in e.args]
            out = factors[0]
            for f in factors[1:]:
                out = out * f
        elif e.is_Pow:
            base, expo = e.args
            b = self._convert(base)
            if expo.is_Integer and 0 < int(expo) <= 4:
                out = b
                for _ in range(int(expo) - 1):
                    out = out * b
            elif expo.is_Integer and -4 <= int(expo) < 0:
                out = b
                for _ in range(-int(expo) - 1):
                    out = out * b
                out = 1 / out
            elif expo == sp.Rational(1, 2):
                out = ca.sqrt(b)
            else:
                out = ca.power(b, self._convert(expo))
        elif e.func in _UNARY:
            out = _UNARY[e.func](self._convert(e.args[0]))
        else:
            raise TypeError(f"cannot translate SymPy {type(e).__name__} ({e}) to CasADi")
        self._memo[e] = out
        return out
