"""Finite-element reference (flexarm_runtime.fem): convergence, closed forms, Rayleigh-Ritz bound."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from scipy.linalg import eigh, null_space

from flexarm_runtime.fem import arm_fe, cantilever_fe, fe_frequencies
from flexarm_runtime.validate import assumed_mode_frequencies, format_table, validation_table

THETA = np.radians([90.0, 60.0])


def _cantilever_roots(count):
    f = lambda b: np.cos(b) * np.cosh(b) + 1.0
    return np.array([brentq(f, (j + 0.5) * np.pi - 1.0, (j + 0.5) * np.pi + 1.0)
                     for j in range(count)])


@pytest.mark.parametrize("gravity", [False, True])
def test_fe_converges_with_element_count(nominal, gravity):
    w40 = fe_frequencies(THETA, nominal, elements=40, count=4, gravity=gravity)
    w80 = fe_frequencies(THETA, nominal, elements=80, count=4, gravity=gravity)
    np.testing.assert_allclose(w40, w80, rtol=1e-4)


def test_geometric_stiffness_gives_the_cantilever_buckling_load():
    # standing cantilever (axis along -X, against gravity), weightless, tip mass 1 kg:
    # the critical g of the tip load is pi^2 EI / (4 L^2) (Euler, clamped-free)
    L, EI = 1.0, 1.0
    bare = cantilever_fe(L, 1e-9, EI, 40, tip_mass=1.0, angle=np.pi)
    loaded = cantilever_fe(L, 1e-9, EI, 40, tip_mass=1.0, angle=np.pi, g=1.0)
    f = bare.free
    T = null_space(bare.constraints[:, f])
    K = T.T @ bare.K[np.ix_(f, f)] @ T
    Kg = T.T @ (loaded.K - bare.K)[np.ix_(f, f)] @ T
    g_critical = 1.0 / eigh(-Kg, K, eigvals_only=True).max()
    assert g_critical == pytest.approx(np.pi**2 * EI / (4 * L**2), rel=1e-6)


def test_gravity_stiffens_a_hanging_link_and_softens_a_standing_one():
    args = dict(L=0.8, rho=1.2, EI=530.0, elements=40, tip_mass=4.0, tip_inertia=1.0)
    w0 = cantilever_fe(**args).frequencies(2)
    hanging = cantilever_fe(**args, angle=0.0, g=9.81).frequencies(2)
    standing = cantilever_fe(**args, angle=np.pi, g=9.81).frequencies(2)
    sideways = cantilever_fe(**args, angle=np.pi / 2, g=9.81).frequencies(2)
    assert np.all(hanging > w0) and np.all(standing < w0)
    np.testing.assert_allclose(sideways, w0, rtol=1e-9)  # no axial force when horizontal


def test_bare_cantilever_matches_beta_squared():
    b = _cantilever_roots(3)
    np.testing.assert_allclose(b, [1.8751, 4.6941, 7.8548], atol=1e-4)
    for L, rho, EI in [(1.6, 1.35, 5200.0), (0.8, 1.2, 530.0)]:
        w = cantilever_fe(L, rho, EI, elements=80).frequencies(3)
        np.testing.assert_allclose(w, b**2 * np.sqrt(EI / rho) / L**2, rtol=1e-4)


def test_cantilever_orientation_does_not_matter():
    w0 = cantilever_fe(1.0, 1.0, 1.0, elements=20, tip_mass=1.0, tip_inertia=0.1).frequencies(4)
    w1 = cantilever_fe(1.0, 1.0, 1.0, elements=20, tip_mass=1.0, tip_inertia=0.1,
                       angle=0.7).frequencies(4)
    np.testing.assert_allclose(w0, w1, rtol=1e-9)


@pytest.mark.parametrize("ratio", [0.5, 2.0, 5.0])
def test_cantilever_tip_mass_matches_frequency_equation(ratio):
    L, rho, EI = 1.6, 1.35, 5200.0
    M = ratio * rho * L

    def f(b):
        return (1.0 + np.cos(b) * np.cosh(b)
                + M / (rho * L) * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b)))

    b1 = brentq(f, 1e-3, 1.8751041)
    w = cantilever_fe(L, rho, EI, elements=80, tip_mass=M).frequencies(1)[0]
    assert w == pytest.approx(b1**2 * np.sqrt(EI / rho) / L**2, rel=1e-4)


def test_mode_shapes_are_mass_normalised_and_clamped(nominal):
    fe = arm_fe(THETA, nominal, elements=20)
    w, X = fe.modes(4)
    np.testing.assert_allclose(X.T @ fe.M @ X, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(X.T @ fe.K @ X, np.diag(w**2), rtol=1e-8, atol=1e-6)
    assert np.all(X[:3] == 0.0)
    np.testing.assert_allclose(fe.constraints @ X, 0.0, atol=1e-10)  # inextensible


def test_assumed_modes_bound_fe_from_above_and_decrease_with_n(derived_models, nominal):
    fe = fe_frequencies(THETA, nominal, elements=80, count=8)
    previous = None
    for n, model in derived_models.items():  # n = 1..4
        am = assumed_mode_frequencies(model, THETA, nominal)
        assert am.size == 2 * n
        assert np.all(am >= fe[:2 * n] * (1 - 1e-6)), (n, am, fe)
        if previous is not None:
            assert np.all(am[:previous.size] <= previous * (1 + 1e-9)), (n, am, previous)
        previous = am


def test_gravity_is_ignored_by_assumed_mode_comparison(model2, nominal):
    # g = 0 in the comparison whatever p.g: the locked frequencies at q* = 0
    a = assumed_mode_frequencies(model2, THETA, nominal)
    b = assumed_mode_frequencies(model2, THETA, nominal.replace(g=0.0))
    np.testing.assert_array_equal(a, b)


def test_validation_table_rows_and_markdown(derived_models, nominal):
    rows = validation_table(ns=(1, 2), elements=40, models=derived_models)
    assert [r["n"] for r in rows] == [1, 2]
    assert len(rows[0]["am"]) == 2 and len(rows[1]["am"]) == 4
    for r in rows:
        np.testing.assert_allclose(r["rel_error"], np.array(r["am"]) / np.array(r["fe"]) - 1)
        assert min(r["rel_error"]) > 0
    text = format_table(rows)
    assert text.count("\n| ") == 4 and "| FE |" in text and "err4" in text
    on = validation_table(ns=(2,), elements=40, models=derived_models, gravity=True)[0]
    assert on["gravity"] is True and on["fe"][0] < rows[1]["fe"][0]  # gravity softens mode 1 here


def test_validate_command_prints_the_table_and_rejects_bad_input(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    flexarm = str(Path(sys.executable).with_name("flexarm"))
    png = tmp_path / "validate.png"
    ok = subprocess.run([flexarm, "validate", "--n-max", "2", "--json", "--out", str(png)],
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    rows = __import__("json").loads(ok.stdout)
    assert [(r["basis"], r["n"]) for r in rows] == [("clamped-free", 1), ("clamped-free", 2),
                                                   ("loaded", 1), ("loaded", 2)]
    assert png.stat().st_size > 1000
    text = subprocess.run([flexarm, "validate", "--n", "2", "--basis", "clamped-free", "--out",
                           str(png)], capture_output=True, text=True, timeout=300).stdout
    assert "| clamped-free | 2 |" in text and "loaded" not in text and str(png) in text
    # Rayleigh-Ritz: the assumed modes sit above the finite elements
    assert all(e > -1e-6 for r in rows for e in r["rel_error"])
    bad = subprocess.run([flexarm, "validate", "--n-max", "0"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
