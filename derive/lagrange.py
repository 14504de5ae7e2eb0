"""Lagrange's equations of the arm: D(z) zdd + h(z, zd) + dV/dz = B1 u (SymPy).

Following sympy.physics.mechanics, an :class:`ArmEquations` is constructed first
and its equations are formed by :meth:`ArmEquations.form_equations`; asking for
a term before that raises a clear error.
"""
from __future__ import annotations

import sympy as sp

from .energies import arm_symbols, kinetic_energy, potential_energy, tip_kinematics
from .basis import BasisSpec, DEFAULT_BASIS, basis_spec
from .modes import modal_constants

__all__ = ["ArmEquations"]


class ArmEquations:
    """Symbolic equations of motion of the arm with ``n`` modes per link.

    Parameters
    ----------
    n : int
        Assumed modes per link, ``n >= 1``.
    basis : BasisSpec, optional
        Mode-shape basis (:mod:`derive.basis`); default the clamped-free modes of
        MODEL.md, the same for both links.  A ``"loaded"`` spec gives each link the
        modes of a cantilever carrying its tip body.

    Attributes (after :meth:`form_equations`)
    ------------------------------------------
    mass_matrix : sympy.Matrix, (k, k)   D(z), the Hessian of K in zd.
    h : sympy.Matrix, (k,)               Ddot zd - dK/dz.
    grad_V : sympy.Matrix, (k,)          dV/dz.
    hess_V : sympy.Matrix, (k, k)        d2V/dz2.
    tip_deflection : sympy.Matrix, (2,)  (w1(L1), w2(L2)) in link frames, m.
    """

    _TERMS = ("mass_matrix", "h", "grad_V", "hess_V", "tip_deflection")

    def __init__(self, n: int, basis: BasisSpec | None = None):
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        self.n = int(n)
        self.basis = basis or basis_spec(DEFAULT_BASIS)
        self.symbols = arm_symbols(self.n)
        if self.basis.name == DEFAULT_BASIS:
            self.constants = modal_constants(self.n)
        else:
            self.constants = tuple(modal_constants(self.n, *self.basis.ratios(i)) for i in (1, 2))
        self._terms: dict | None = None

    @property
    def k(self) -> int:
        return self.symbols.k

    def form_equations(self) -> "ArmEquations":
        """Form K, V and every term of the equations of motion."""
        s, c = self.symbols, self.constants
        z, zd = sp.Matrix(s.z), sp.Matrix(s.zd)
        K = kinetic_energy(s, c)
        V = potential_energy(s, c)
        momentum = sp.Matrix([sp.diff(K, v) for v in s.zd])          # D zd
        D = sp.Matrix(self.k, self.k, lambda i, j: sp.diff(momentum[i], s.zd[j]))
        # h = Ddot zd - dK/dz, with Ddot zd = (d(D zd)/dz) zd: k^2 derivatives, not k^3.
        h = momentum.jacobian(z) * zd - sp.Matrix([sp.diff(K, v) for v in s.z])
        grad_V = sp.Matrix([sp.diff(V, v) for v in s.z])
        hess_V = grad_V.jacobian(z)
        kin = tip_kinematics(s, c)
        self._terms = {
            "kinetic": K, "potential": V, "mass_matrix": D, "h": h,
            "grad_V": grad_V, "hess_V": hess_V,
            "tip_deflection": sp.Matrix([kin["e1"], kin["e2"]]),
        }
        return self

    def _get(self, name):
        if self._terms is None:
            raise RuntimeError(f"ArmEquations.{name} is not formed yet: call form_equations() first")
        return self._terms[name]

    kinetic = property(lambda self: self._get("kinetic"))
    potential = property(lambda self: self._get("potential"))
    mass_matrix = property(lambda self: self._get("mass_matrix"))
    h = property(lambda self: self._get("h"))
    grad_V = property(lambda self: self._get("grad_V"))
    hess_V = property(lambda self: self._get("hess_V"))
    tip_deflection = property(lambda self: self._get("tip_deflection"))
