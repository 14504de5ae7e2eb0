"""The load-aware ("loaded") mode-shape basis: roots, Ritz bounds, physics checks, refusal.

The tip-body frequency equation is written here in closed form, independently of
derive.modes (which solves the 2 x 2 determinant of the tip conditions), and
solved with scipy's brentq.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import eigh
from scipy.optimize import brentq

from derive.basis import BasisSpec, basis_spec
from derive.fingerprint import derivation_hash
from derive.modes import clamped_free_roots, loaded_roots, modal_constants
from flexarm_runtime import ArmParams, StaleModelError, load_model
from flexarm_runtime.fem import cantilever_fe, fe_frequencies
from flexarm_runtime.validate import assumed_mode_frequencies, validation_table
from flexarm_testutils import central_jacobian, max_rel_err, random_params, random_state

THETA = np.radians([90.0, 60.0])
REPO = Path(__file__).resolve().parent.parent


def _closed_form(b, mu, iota):
    """Clamped beam, tip mass mu rho L and tip inertia iota rho L^3: the frequency equation."""
    c, ch, s, sh = np.cos(b), np.cosh(b), np.sin(b), np.sinh(b)
    return (1 + c * ch + mu * b * (c * sh - s * ch) - iota * b**3 * (ch * s + sh * c)
            + mu * iota * b**4 * (1 - c * ch)) / ch


def _closed_form_roots(count, mu, iota):
    grid = np.linspace(0.01, (count + 2) * np.pi, 20000)
    f = _closed_form(grid, mu, iota)
    idx = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0][:count]
    return np.array([brentq(_closed_form, grid[i], grid[i + 1], args=(mu, iota), xtol=1e-14)
                     for i in idx])


def _ritz_cantilever(c, mu, iota):
    """b^2 of a single cantilever with tip body (mu, iota) from the basis c's modal integrals:
    sqrt(eig(S, G + mu e e^T + iota d d^T)); omega = b^2 sqrt(EI / rho) / L^2."""
    G, S = np.array(c.gram, float), np.array(c.stiffness, float)
    e, d = np.array(c.tip_value, float), np.array(c.tip_slope, float)
    lam = eigh(S, G + mu * np.outer(e, e) + iota * np.outer(d, d), eigvals_only=True)
    return np.sqrt(np.sqrt(lam))


@pytest.fixture(scope="session")
def loaded_models(tmp_path_factory):
    """Loaded-basis models n = 1, 4 derived into a temporary root, plus the committed n = 2."""
    from derive.codegen import derive_model
    root = tmp_path_factory.mktemp("derived-loaded")
    models = {2: load_model(2, basis="loaded")}
    for n in (1, 4):
        derive_model(n, root=root, basis="loaded")
        models[n] = load_model(n, root=root, basis="loaded")
    return dict(sorted(models.items()))


def test_lumped_loads_of_the_nominal_arm(nominal):
    spec = basis_spec("loaded", nominal.as_dict())
    (M1, J1, rho1, L1), (M2, J2, rho2, L2) = spec.links
    assert M1 == pytest.approx(4.6 + 1.2 * 0.8 + 4.0)
    assert J1 == pytest.approx(0.46 + 1.2 * 0.8**3 / 3 + 4.0 * 0.8**2 + 1.0)
    assert (M2, J2, rho1, L1, rho2, L2) == (4.0, 1.0, 1.35, 1.6, 1.2, 0.8)
    manifest = json.loads((REPO / "generated/n2-loaded/manifest.json").read_text())
    assert BasisSpec.from_manifest(manifest["basis"]) == spec
    assert "basis" not in json.loads((REPO / "generated/n2/manifest.json").read_text())


def test_bare_cantilever_both_bases_and_fe_give_beta_squared():
    # the loaded code path with no tip body finds the clamped-free roots and modes
    b_cf = np.array([float(b) for b in clamped_free_roots(4)])
    b_ld = np.array([float(b) for b in loaded_roots(4, 0, 0)])
    np.testing.assert_allclose(b_ld, b_cf, rtol=1e-14)
    from derive.modes import _loaded_constants
    for c in (modal_constants(4), _loaded_constants(4, 0, 0)):
        np.testing.assert_allclose(_ritz_cantilever(c, 0, 0), b_cf, rtol=1e-10)
        np.testing.assert_allclose(np.array(c.gram, float), np.eye(4), atol=1e-12)
    for L, rho, EI in [(1.6, 1.35, 5200.0), (0.8, 1.2, 530.0)]:
        w = cantilever_fe(L, rho, EI, elements=80).frequencies(4)
        np.testing.assert_allclose(w, b_cf**2 * np.sqrt(EI / rho) / L**2, rtol=1e-4)


@pytest.mark.parametrize("mu, iota", [(0.5, 0.0), (4.43, 0.764), (4.17, 1.63), (1.0, 0.05)])
def test_tip_body_roots_match_closed_form_and_fe(mu, iota):
    ref = _closed_form_roots(4, mu, iota)
    c = modal_constants(4, mu, iota)
    b = np.array([float(x) for x in c.roots])
    np.testing.assert_allclose(b, ref, rtol=1e-10)
    # the basis is exact for its own tip body: the Ritz frequencies are the roots
    np.testing.assert_allclose(_ritz_cantilever(c, mu, iota), ref, rtol=1e-9)
    # and the FE of the same cantilever agrees (no root missed by the scan)
    L, rho, EI = 1.6, 1.35, 5200.0
    w = cantilever_fe(L, rho, EI, elements=80, tip_mass=mu * rho * L,
                      tip_inertia=iota * rho * L**3).frequencies(4)
    np.testing.assert_allclose(w, ref**2 * np.sqrt(EI / rho) / L**2, rtol=1e-5)


def test_loaded_modes_are_orthogonal_in_the_tip_mass_operator_only():
    mu, iota = 4.43, 0.764
    c = modal_constants(3, mu, iota)
    G, S = np.array(c.gram, float), np.array(c.stiffness, float)
    e, d = np.array(c.tip_value, float), np.array(c.tip_slope, float)
    Mt = G + mu * np.outer(e, e) + iota * np.outer(d, d)
    np.testing.assert_allclose(Mt - np.diag(np.diag(Mt)), 0.0, atol=1e-12)
    assert np.max(np.abs(G - np.diag(np.diag(G)))) > 1e-2      # plain Gram is not diagonal
    np.testing.assert_allclose(np.diag(G), 1.0, rtol=1e-14)    # int phi^2 = L
    b4 = np.array([float(x) for x in c.roots]) ** 4
    np.testing.assert_allclose(S, b4[:, None] * Mt, rtol=1e-10, atol=1e-9)


def test_rayleigh_ritz_bound_decrease_and_targets(loaded_models, nominal):
    fe = fe_frequencies(THETA, nominal, elements=80, count=8)
    previous = None
    for n, model in loaded_models.items():  # n = 1, 2, 4
        assert model.basis == "loaded"
        am = assumed_mode_frequencies(model, THETA, nominal)
        assert am.size == 2 * n
        # FE (80 elements) is itself within ~3e-8 of the continuum, from above
        assert np.all(am >= fe[:2 * n] * (1 - 1e-7)), (n, am, fe)
        if previous is not None:
            assert np.all(am[:previous.size] <= previous * (1 + 1e-9)), (n, am, previous)
        previous = am
    err = {n: assumed_mode_frequencies(m, THETA, nominal)[:4] / fe[:min(4, 2 * n)] - 1
           for n, m in loaded_models.items()}
    assert np.all(np.abs(err[2][:2]) < 0.01) and np.all(np.abs(err[2][2:4]) < 0.05)
    assert np.all(np.abs(err[4]) < 0.01)


def test_loaded_basis_beats_clamped_free_at_every_n(loaded_models, derived_models, nominal):
    for n in (1, 2, 4):
        a = assumed_mode_frequencies(loaded_models[n], THETA, nominal)
        c = assumed_mode_frequencies(derived_models[n], THETA, nominal)
        assert np.all(a < c), (n, a, c)
    row = validation_table(ns=(2,), elements=20, models={2: loaded_models[2]}, basis="loaded")[0]
    assert row["basis"] == "loaded" and max(row["rel_error"]) < 0.01
    with pytest.raises(ValueError, match="has basis 'clamped-free', table asked for 'loaded'"):
        validation_table(ns=(2,), elements=20, models={2: derived_models[2]}, basis="loaded")


def test_gravity_gap_to_fe_is_the_missing_axial_force_term(nominal):
    """With gravity, MODEL.md's V has no foreshortening: adding link 2's 1/2 int N w2'^2
    (N the static axial force, compression here) to K_q closes the gap to the FE."""
    model = load_model(2, basis="loaded")
    c = modal_constants(2, *basis_spec("loaded", nominal.as_dict()).ratios(2))
    b, sg = np.array(c.roots, float), np.array(c.sigma, float)
    xg, wg = np.polynomial.legendre.leggauss(200)
    xi, w = (xg + 1) / 2, wg / 2
    bx = np.outer(xi, b)
    raw = np.cosh(bx) - np.cos(bx) - sg * (np.sinh(bx) - np.sin(bx))
    dphi = b * (np.sinh(bx) + np.sin(bx) - sg * (np.cosh(bx) - np.cos(bx)))
    dphi = dphi / np.sqrt(w @ raw**2) / nominal.L2
    N = nominal.g * np.cos(THETA.sum()) * (nominal.m_p + nominal.rho2 * nominal.L2 * (1 - xi))
    z = np.concatenate([THETA, np.zeros(4)])
    D, H = model.mass_matrix(z, nominal), model.hess_V(z, nominal)
    H[4:, 4:] += nominal.L2 * (dphi * (w * N)[:, None]).T @ dphi
    am = np.sqrt(eigh(H[2:, 2:], D[2:, 2:], eigvals_only=True))
    fe = fe_frequencies(THETA, nominal, elements=40, count=4, gravity=True)
    gap = assumed_mode_frequencies(model, THETA, nominal, gravity=True) / fe - 1
    assert np.all(gap[:3] > 8e-4)                             # 0.1-0.5 % without the term
    np.testing.assert_allclose(am[:3], fe[:3], rtol=5e-5)      # basis error only with it


def test_loaded_model_D_is_symmetric_positive_definite():
    model = load_model(2, basis="loaded")
    rng = np.random.default_rng(8)
    for _ in range(20):
        p = random_params(rng)
        z, _ = random_state(rng, 2)
        D = model.mass_matrix(z, p)
        np.testing.assert_allclose(D, D.T, rtol=0, atol=1e-12 * np.abs(D).max())
        assert np.linalg.eigvalsh(D).min() > 0


def test_loaded_model_conserves_energy_over_a_free_run(nominal):
    model = load_model(2, basis="loaded")
    k, pv = model.k, nominal.as_vector()
    fd, u0 = model.compiled("forward_dynamics"), np.zeros(2)
    rng = np.random.default_rng(81)
    x0 = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(-1e-5, 1e-5, k - 2),
                         rng.uniform(-0.3, 0.3, 2), rng.uniform(-1e-4, 1e-4, k - 2)])
    sol = solve_ivp(lambda t, x: np.concatenate([x[k:], fd(x[:k], x[k:], u0, pv)[0][:, 0]]),
                    (0.0, 3.0), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.status == 0
    E = np.array([sum(model.energy(y[:k], y[k:], nominal)) for y in sol.y.T])
    K = np.array([model.energy(y[:k], y[k:], nominal)[0] for y in sol.y.T])
    assert K.max() > 0.5
    assert np.max(np.abs(E - E[0])) < 1e-8 * max(abs(E[0]), K.max())


def test_loaded_model_jacobians_against_finite_differences():
    model = load_model(2, basis="loaded")
    rng = np.random.default_rng(82)
    p = random_params(rng)
    z, zd = random_state(rng, 2)
    fd_hess = central_jacobian(lambda x: model.grad_V(x, p), z, 1e-6)
    assert max_rel_err(model.hess_V(z, p), fd_hess) < 1e-6
    fd_grad = central_jacobian(lambda x: np.array([model.energy(x, zd, p)[1]]), z, 1e-6)[0]
    assert max_rel_err(model.grad_V(z, p), fd_grad) < 1e-6
    # D is the Hessian of K in zd: K(zd) = 1/2 zd^T D zd exactly
    K = model.energy(z, zd, p)[0]
    assert K == pytest.approx(0.5 * zd @ model.mass_matrix(z, p) @ zd, rel=1e-12)


def test_basis_is_part_of_the_derivation_hash(nominal):
    spec = basis_spec("loaded", nominal.as_dict())
    other = basis_spec("loaded", nominal.replace(m_p=4.5).as_dict())
    hashes = {derivation_hash(2), derivation_hash(2, spec), derivation_hash(2, other)}
    assert len(hashes) == 3
    assert derivation_hash(2, basis_spec("clamped-free")) == derivation_hash(2)


def test_basis_mismatch_is_refused(tmp_path):
    shutil.copytree(REPO / "generated/n2-loaded", tmp_path / "n2")
    shutil.copytree(REPO / "generated/n2", tmp_path / "n2-loaded")
    for basis, found in (("clamped-free", "loaded"), ("loaded", "clamped-free")):
        with pytest.raises(StaleModelError, match=f"basis mismatch: the code is for basis "
                                                  f"'{found}', '{basis}' was asked for"):
            load_model(2, root=tmp_path, basis=basis)
    # loads edited in the manifest: refused as well
    shutil.rmtree(tmp_path / "n2-loaded")
    shutil.copytree(REPO / "generated/n2-loaded", tmp_path / "n2-loaded")
    mpath = tmp_path / "n2-loaded/manifest.json"
    manifest = json.loads(mpath.read_text())
    manifest["basis"]["links"][1]["tip_mass"] = 4.5
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(StaleModelError, match="basis loads differ"):
        load_model(2, root=tmp_path, basis="loaded")
    with pytest.raises(ValueError, match="basis must be one of clamped-free, loaded, got 'bare'"):
        load_model(2, basis="bare")


def test_simulate_and_cli_with_the_loaded_basis(tmp_path):
    from flexarm_runtime.simulate import simulate
    r = simulate("3B", basis="loaded", t_end=0.3)
    assert r.summary()["basis"] == "loaded" and r.metrics["outcome"] == "ok"
    assert "basis" not in simulate("3B", t_end=0.3).summary()
    flexarm = str(Path(sys.executable).with_name("flexarm"))
    png = tmp_path / "v.png"
    ok = subprocess.run([flexarm, "validate", "--n", "2", "--basis", "loaded", "--gravity", "on",
                         "--json", "--out", str(png)], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    rows = json.loads(ok.stdout)
    assert [(r["n"], r["basis"], r["gravity"]) for r in rows] == [(2, "loaded", True)]
    assert png.stat().st_size > 1000
    bad = subprocess.run([flexarm, "simulate", "3B", "--basis", "bare"], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
