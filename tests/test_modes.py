"""Clamped-free roots and modal constants (derive.modes) against closed forms and quadrature.

The mode shapes are rebuilt here from MODEL.md's formula, independently of
derive.modes, and integrated with mpmath at 30 digits.
"""
from __future__ import annotations

import mpmath
import pytest

from derive import MAX_MODES
from derive.modes import clamped_free_roots, modal_constants

KNOWN_ROOTS = ("1.8751040687", "4.6940911330", "7.8547574382", "10.9955407349")


def _f(b):
    return mpmath.cos(b) * mpmath.cosh(b) + 1


def _shape(b):
    """MODEL.md: Phi(xi) = cosh - cos - sigma (sinh - sin), and its 2nd derivative, unnormalised."""
    sigma = (mpmath.cosh(b) + mpmath.cos(b)) / (mpmath.sinh(b) + mpmath.sin(b))

    def phi(x):
        return (mpmath.cosh(b * x) - mpmath.cos(b * x)
                - sigma * (mpmath.sinh(b * x) - mpmath.sin(b * x)))

    def ddphi(x):
        return b**2 * (mpmath.cosh(b * x) + mpmath.cos(b * x)
                       - sigma * (mpmath.sinh(b * x) + mpmath.sin(b * x)))
    return sigma, phi, ddphi


def _quad(fun):
    return mpmath.quad(fun, mpmath.linspace(0, 1, 9))


def test_roots_solve_frequency_equation_to_1e25():
    with mpmath.workdps(30):
        roots = clamped_free_roots(4)
        assert len(roots) == 4
        for b in roots:
            assert abs(_f(b)) < mpmath.mpf("1e-25")


def test_roots_match_known_values():
    roots = clamped_free_roots(4)
    for b, known in zip(roots, KNOWN_ROOTS):
        assert abs(b - mpmath.mpf(known)) < 1e-9   # known values quoted to 10 decimals


def test_roots_are_the_first_n_in_order_up_to_max_modes():
    """Each b_j is *the j-th* root: it lies on the known side of (j - 1/2) pi, at the
    asymptotic distance 2 exp(-(j - 1/2) pi) (within 25 %), so none is skipped or repeated."""
    with mpmath.workdps(30):
        roots = clamped_free_roots(MAX_MODES)
        assert len(roots) == MAX_MODES
        for j, b in enumerate(roots, start=1):
            assert abs(_f(b)) / mpmath.cosh(b) < mpmath.mpf("1e-25")
            if j == 1:
                assert abs(b - mpmath.mpf(KNOWN_ROOTS[0])) < 1e-9
                continue
            centre = (j - mpmath.mpf(1) / 2) * mpmath.pi
            offset = (b - centre) * (-1) ** (j + 1)          # + for odd j, - for even j
            asymptotic = 2 * mpmath.exp(-centre)
            assert 0.75 * asymptotic < offset < 1.25 * asymptotic, (j, b)


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_roots_reject_bad_n(bad):
    with pytest.raises(ValueError):
        clamped_free_roots(bad)


@pytest.mark.parametrize("n", [1, 4])
def test_modal_constants_closed_forms(n):
    """int Phi = 2 sigma / b, int xi Phi = 2 / b^2, Phi(1) = +-2 (alternating, + first),
    G = I, S = diag(b^4); all to 1e-20 relative (mpmath, 30 digits)."""
    c = modal_constants(n)
    tol = mpmath.mpf("1e-20")
    assert c.n == n and len(c.roots) == n
    with mpmath.workdps(30):
        for j, b in enumerate(c.roots):
            sigma = (mpmath.cosh(b) + mpmath.cos(b)) / (mpmath.sinh(b) + mpmath.sin(b))
            assert abs(c.sigma[j] - sigma) < tol
            assert abs(c.mean[j] - 2 * sigma / b) < tol
            assert abs(c.first_moment[j] - 2 / b**2) < tol
            assert abs(c.tip_value[j] - 2 * (-1) ** j) < tol
            for k in range(n):
                assert abs(c.gram[j][k] - (1 if j == k else 0)) < tol
                expected = b**4 if j == k else 0
                assert abs(c.stiffness[j][k] - expected) < tol * b**4


def test_tip_slope_and_boundary_conditions_of_rebuilt_shapes():
    """Phi(0) = Phi'(0) = 0 (clamped), Phi''(1) = Phi'''(1) = 0 (free), and the module's
    tip slope equals Phi'(1) of the shape rebuilt from MODEL.md (numerical mpmath.diff)."""
    c = modal_constants(4)
    with mpmath.workdps(30):
        for j, b in enumerate(c.roots):
            _, phi, _ = _shape(b)
            norm = mpmath.sqrt(_quad(lambda x: phi(x) ** 2))
            shape = lambda x: phi(x) / norm  # noqa: E731
            scale = b**3
            assert abs(shape(0)) < 1e-25
            assert abs(mpmath.diff(shape, 0)) < 1e-20 * b
            assert abs(mpmath.diff(shape, 1, 2)) < 1e-18 * scale
            assert abs(mpmath.diff(shape, 1, 3)) < 1e-18 * scale
            assert abs(mpmath.diff(shape, 1) - c.tip_slope[j]) < 1e-18 * b
            # the standard form already has int Phi^2 = 1 (so |Phi(1)| = 2)
            assert abs(norm - 1) < 1e-25


def test_orthogonality_by_quadrature():
    """The code assumes int Phi_j Phi_k = 0 and int Phi_j'' Phi_k'' = 0 for j != k;
    check it by quadrature of the rebuilt shapes (|off-diagonal| < 1e-20 of the diagonal)."""
    n = 4
    c = modal_constants(n)
    with mpmath.workdps(30):
        shapes = [_shape(b) for b in c.roots]
        for j in range(n):
            for k in range(j, n):
                gram = _quad(lambda x: shapes[j][1](x) * shapes[k][1](x))
                stiff = _quad(lambda x: shapes[j][2](x) * shapes[k][2](x))
                if j == k:
                    assert abs(gram - 1) < 1e-20
                    assert abs(stiff - c.roots[j] ** 4) < 1e-20 * c.roots[j] ** 4
                else:
                    assert abs(gram) < 1e-20
                    assert abs(stiff) < 1e-20 * c.roots[k] ** 4


def test_constants_are_consistent_across_n():
    """The first modes do not depend on how many are asked for."""
    c2, c4 = modal_constants(2), modal_constants(4)
    for field in ("roots", "sigma", "mean", "first_moment", "tip_value", "tip_slope"):
        a, b = getattr(c2, field), getattr(c4, field)
        for x, y in zip(a, b[:2]):
            assert abs(x - y) < 1e-25 * max(1, abs(y))
