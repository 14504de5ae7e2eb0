"""Clamped-free (cantilever) mode shapes: roots and dimensionless modal integrals.

With xi = x / L and b_j = beta_j L the j-th root of ``cos b cosh b = -1``, the
mode shape of MODEL.md is

    Phi_j(xi) = cosh(b_j xi) - cos(b_j xi) - sigma_j (sinh(b_j xi) - sin(b_j xi)),

normalised so that ``int_0^1 Phi_j^2 dxi = 1`` (that is ``int_0^L phi_j^2 dx = L``).
Every modal integral the energies need is a dimensionless number computed here once
per n, at high precision with mpmath; :mod:`derive.energies` scales them by the
physical parameters symbolically:

    int rho phi_j dx        = rho L   * m_j        m_j = int Phi_j
    int rho x phi_j dx      = rho L^2 * s_j        s_j = int xi Phi_j
    int rho phi_j phi_k dx  = rho L   * G_jk       G   = int Phi Phi^T  (identity)
    phi_j(L)                = e_j                  e_j = Phi_j(1)       (+-2)
    phi_j'(L)               = d_j / L              d_j = Phi_j'(1)
    int (phi_j'')(phi_k'') dx = S_jk / L^3         S   = int Phi'' Phi''^T = diag(b^4)
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mpmath

__all__ = ["ModalConstants", "clamped_free_roots", "modal_constants"]

#: Working precision (decimal digits) of the modal computations.
DIGITS = 30


def clamped_free_roots(n: int) -> tuple[mpmath.mpf, ...]:
    """The first ``n`` positive roots b of ``cos(b) cosh(b) = -1``.

    The j-th root lies within about exp(-(j - 1/2) pi) of (j - 1/2) pi (above it
    for odd j, below for even j); it is bracketed in ((j - 1) pi, j pi), where
    cos(b) cosh(b) + 1 changes sign once, and refined by mpmath's Anderson
    solver, so no value is typed in.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    with mpmath.workdps(DIGITS):
        f = lambda b: mpmath.cos(b) * mpmath.cosh(b) + 1  # noqa: E731
        roots = []
        for j in range(1, int(n) + 1):
            lo, hi = (j - 1) * mpmath.pi + mpmath.mpf("0.1"), j * mpmath.pi
            roots.append(mpmath.findroot(f, (lo, hi), solver="anderson"))
        return tuple(roots)


@dataclass(frozen=True)
class ModalConstants:
    """Dimensionless modal integrals of the first ``n`` clamped-free modes.

    All entries are ``mpmath.mpf`` at :data:`DIGITS` digits; matrices are tuples of rows.
    """

    n: int
    roots: tuple          # b_j = beta_j L, shape (n,)
    sigma: tuple          # sigma_j, shape (n,)
    mean: tuple           # m_j = int Phi_j dxi, shape (n,)
    first_moment: tuple   # s_j = int xi Phi_j dxi, shape (n,)
    gram: tuple           # G_jk = int Phi_j Phi_k dxi, shape (n, n)
    tip_value: tuple      # e_j = Phi_j(1), shape (n,)
    tip_slope: tuple      # d_j = Phi_j'(1), shape (n,)
    stiffness: tuple      # S_jk = int Phi_j'' Phi_k'' dxi, shape (n, n)


def _shape(b, sigma, scale):
    """Phi, Phi', Phi'' as functions of xi for root b."""
    def phi(x):
        return scale * (mpmath.cosh(b * x) - mpmath.cos(b * x)
                        - sigma * (mpmath.sinh(b * x) - mpmath.sin(b * x)))

    def dphi(x):
        return scale * b * (mpmath.sinh(b * x) + mpmath.sin(b * x)
                            - sigma * (mpmath.cosh(b * x) - mpmath.cos(b * x)))

    def ddphi(x):
        return scale * b**2 * (mpmath.cosh(b * x) + mpmath.cos(b * x)
                               - sigma * (mpmath.sinh(b * x) + mpmath.sin(b * x)))
    return phi, dphi, ddphi


@lru_cache(maxsize=None)
def modal_constants(n: int) -> ModalConstants:
    """Compute the :class:`ModalConstants` of the first ``n`` modes (cached per n)."""
    roots = clamped_free_roots(n)
    with mpmath.workdps(DIGITS):
        sigmas, shapes = [], []
        for b in roots:
            sigma = (mpmath.cosh(b) + mpmath.cos(b)) / (mpmath.sinh(b) + mpmath.sin(b))
            phi, _, _ = _shape(b, sigma, 1)
            norm = mpmath.sqrt(mpmath.quad(lambda x: phi(x) ** 2, [0, 0.5, 1]))
            sigmas.append(sigma)
            shapes.append(_shape(b, sigma, 1 / norm))

        def quad(fun):
            return mpmath.quad(fun, mpmath.linspace(0, 1, 4))

        # Off-diagonal entries vanish exactly (the clamped-free problem is self-adjoint);
        # tests/test_modes.py checks that by quadrature.  The diagonals are integrated.
        zero = mpmath.mpf(0)
        gram = tuple(tuple(quad(lambda x: shapes[j][0](x) ** 2) if j == k else zero
                           for k in range(n)) for j in range(n))
        stiff = tuple(tuple(quad(lambda x: shapes[j][2](x) ** 2) if j == k else zero
                            for k in range(n)) for j in range(n))
        return ModalConstants(
            n=n,
            roots=roots,
            sigma=tuple(sigmas),
            mean=tuple(quad(s[0]) for s in shapes),
            first_moment=tuple(quad(lambda x, s=s: x * s[0](x)) for s in shapes),
            gram=gram,
            tip_value=tuple(s[0](1) for s in shapes),
            tip_slope=tuple(s[1](1) for s in shapes),
            stiffness=stiff,
        )
