"""Mode shapes of a clamped beam: roots and dimensionless modal integrals.

Bare clamped-free (cantilever) modes by default (MODEL.md); with a tip mass
ratio mu and a tip inertia ratio iota (``modal_constants(n, mu, iota)``, the
``"loaded"`` basis of :mod:`derive.basis`) the modes of a cantilever carrying
a tip body.  With xi = x / L and b_j = beta_j L the j-th root of
``cos b cosh b = -1``, the clamped-free mode shape of MODEL.md is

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

Tip-loaded modes (mu = M / (rho L), iota = J / (rho L^3)) have the same form
``Phi = C - sigma S`` (C = cosh - cos, S = sinh - sin: clamped at xi = 0) and,
at xi = 1, the tip body's conditions (natural conditions of the beam's
variational form with the body's kinetic energy added)

    d2Phi(1) = iota b^4 dPhi(1),      d3Phi(1) = -mu b^4 Phi(1);

the 2 x 2 determinant of these two conditions is the frequency equation.  Its
roots are bracketed by a sign scan of the scaled determinant and refined by
mpmath, never typed in.  The loaded modes are orthogonal in the mass operator
*with* the tip body (int Phi_j Phi_k + mu Phi_j(1) Phi_k(1) + iota dPhi_j(1)
dPhi_k(1)), not in plain int Phi_j Phi_k, so G and S are integrated entry by
entry, off-diagonals included; :mod:`derive.energies` uses the full matrices.
The clamped-free path is left exactly as it was (zero off-diagonals), so its
generated code does not change.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mpmath

__all__ = ["ModalConstants", "clamped_free_roots", "loaded_frequency_function", "loaded_roots",
           "modal_constants"]

#: Working precision (decimal digits) of the modal computations.
DIGITS = 30

#: Step of the sign scan that brackets the loaded roots (roots are >= ~1 apart).
SCAN_STEP = "0.01"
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



def _tip_rows(b, mu, iota):
    """Scaled rows of the tip conditions for C and S at xi = 1: ((r1C, r1S), (r2C, r2S)).

    Row 1 is ``(d2Phi - iota b^4 dPhi) / b^2``, row 2 ``(d3Phi + mu b^4 Phi) / b^3``.
    """
    ch, c, sh, s = mpmath.cosh(b), mpmath.cos(b), mpmath.sinh(b), mpmath.sin(b)
    r1 = ((ch + c) - iota * b**3 * (sh + s), (sh + s) - iota * b**3 * (ch - c))
    r2 = ((sh - s) + mu * b * (ch - c), (ch + c) + mu * b * (sh - s))
    return r1, r2


def loaded_frequency_function(b, mu, iota):
    """Frequency determinant of the clamped beam with tip body (mu, iota), scaled to O(1).

    Zero at b = beta L of every mode; equals ``2 (1 + cos b cosh b) / cosh b`` for
    mu = iota = 0.
    """
    r1, r2 = _tip_rows(b, mu, iota)
    return (r1[0] * r2[1] - r1[1] * r2[0]) / (mpmath.cosh(b) * (1 + iota * b**3) * (1 + mu * b))


def loaded_roots(n: int, mu, iota) -> tuple[mpmath.mpf, ...]:
    """The first ``n`` positive roots b of the tip-body frequency equation.

    Brackets are found by a sign scan of :func:`loaded_frequency_function` in
    steps of :data:`SCAN_STEP` from b = 0.01 (the equation's b = 0 root is
    trivial) and refined by mpmath's Anderson solver inside each bracket.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    with mpmath.workdps(DIGITS):
        mu, iota = mpmath.mpf(mu), mpmath.mpf(iota)
        if mu < 0 or iota < 0:
            raise ValueError(f"tip mass and inertia ratios must be >= 0, got {mu}, {iota}")
        f = lambda b: loaded_frequency_function(b, mu, iota)  # noqa: E731
        step = mpmath.mpf(SCAN_STEP)
        roots, lo = [], mpmath.mpf("0.01")
        f_lo, top = f(lo), (int(n) + 2) * mpmath.pi
        while len(roots) < int(n):
            hi = lo + step
            if hi > top:
                raise RuntimeError(f"found only {len(roots)} of {n} tip-body roots below {top}")
            f_hi = f(hi)
            if f_lo == 0:
                roots.append(lo)
            elif f_lo * f_hi < 0:
                roots.append(mpmath.findroot(f, (lo, hi), solver="anderson"))
            lo, f_lo = hi, f_hi
        return tuple(roots)

@dataclass(frozen=True)
class ModalConstants:
    """Dimensionless modal integrals of the first ``n`` modes (clamped-free or tip-loaded).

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
    mass_ratio: object = 0       # mu = M / (rho L) of the tip body (0: clamped-free)
    inertia_ratio: object = 0    # iota = J / (rho L^3)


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
def modal_constants(n: int, mass_ratio=0, inertia_ratio=0) -> ModalConstants:
    """Compute the :class:`ModalConstants` of the first ``n`` modes (cached).

    Parameters
    ----------
    n : int
        Number of modes, >= 1.
    mass_ratio, inertia_ratio : float, optional
        Tip body ``mu = M / (rho L)`` and ``iota = J / (rho L^3)``; both 0 (default)
        gives MODEL.md's clamped-free modes, anything else the tip-loaded modes.
    """
    if mass_ratio or inertia_ratio:
        return _loaded_constants(n, mass_ratio, inertia_ratio)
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


def _gauss_nodes(intervals: int = 8, degree: int = 40) -> tuple[list, list]:
    """Composite Gauss-Legendre nodes and weights on [0, 1] at :data:`DIGITS` digits."""
    X, W = mpmath.gauss_quadrature(degree, "legendre")   # on [-1, 1]
    h = mpmath.mpf(1) / intervals
    xs = [h * (i + (x + 1) / 2) for i in range(intervals) for x in X]
    ws = [h * w / 2 for _ in range(intervals) for w in W]
    return xs, ws


def _loaded_constants(n: int, mass_ratio, inertia_ratio) -> ModalConstants:
    """Tip-loaded modes: sigma from the better-conditioned tip row, full G and S by quadrature.

    The integrands are entire functions (b <= ~25 for n <= 8), so a composite
    Gauss-Legendre rule (8 x 40 nodes) integrates them to the working precision;
    every shape is evaluated once at the nodes and the integrals are weighted sums.
    """
    roots = loaded_roots(n, mass_ratio, inertia_ratio)
    with mpmath.workdps(DIGITS):
        mu, iota = mpmath.mpf(mass_ratio), mpmath.mpf(inertia_ratio)
        xs, ws = _gauss_nodes()

        def integral(values):
            return mpmath.fsum(w * v for w, v in zip(ws, values))

        sigmas, shapes, phis, dd = [], [], [], []
        for b in roots:
            r1, r2 = _tip_rows(b, mu, iota)
            row = r1 if abs(r1[1]) >= abs(r2[1]) else r2
            sigma = row[0] / row[1]
            phi, _, _ = _shape(b, sigma, 1)
            norm = mpmath.sqrt(integral([phi(x) ** 2 for x in xs]))
            sigmas.append(sigma)
            shape = _shape(b, sigma, 1 / norm)
            shapes.append(shape)
            phis.append([shape[0](x) for x in xs])
            dd.append([shape[2](x) for x in xs])
        gram = tuple(tuple(integral([a * c for a, c in zip(phis[j], phis[k])])
                           for k in range(n)) for j in range(n))
        stiff = tuple(tuple(integral([a * c for a, c in zip(dd[j], dd[k])])
                            for k in range(n)) for j in range(n))
        return ModalConstants(
            n=n, roots=roots, sigma=tuple(sigmas),
            mean=tuple(integral(v) for v in phis),
            first_moment=tuple(integral([x * f for x, f in zip(xs, v)]) for v in phis),
            gram=gram,
            tip_value=tuple(s[0](1) for s in shapes),
            tip_slope=tuple(s[1](1) for s in shapes),
            stiffness=stiff, mass_ratio=mu, inertia_ratio=iota,
        )
