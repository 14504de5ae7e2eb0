"""Independent finite-element check with Exudyn (flexarm_runtime.exudyn_arm / exudyn_check).

Skipped, with the reason printed, when the exudyn wheel is not installed (it is the
``fe`` extra, not a runtime dependency).  Numbers pinned here were measured with
exudyn 1.13.6 at theta* = (90, 60) deg on the nominal arm (docs/report_parts/exudyn.md).
"""
from __future__ import annotations

import numpy as np
import pytest

try:  # pytest.importorskip, but also for a wheel that is present and fails to import
    import exudyn  # noqa: F401
except ImportError:
    pytest.skip("exudyn wheel not installed: the Exudyn finite-element checks are skipped",
                allow_module_level=True)

from flexarm_runtime.exudyn_arm import build_arm, exudyn_frequencies, solve_static  # noqa: E402
from flexarm_runtime.exudyn_check import (free_table, history_errors, locked_table,  # noqa: E402
                                          our_release, release_comparison, format_check)
from flexarm_runtime.fem import fe_frequencies  # noqa: E402

pytestmark = pytest.mark.exudyn

THETA = np.radians([90.0, 60.0])


@pytest.fixture(scope="module")
def locked_g(derived_models):
    return locked_table(derived_models, gravity=True)


def test_exudyn_matches_fem_with_gravity_off(nominal):
    """Two independent FE codes (ANCF cables vs fem.py's inextensible frame elements).

    Measured: -5.7e-8, -4.5e-7, -5.6e-6, -2.5e-7; the 5.6e-6 on mode 3 is the finite
    axial stiffness (1e6 EI/L^2: mode 3 moves by 5e-6 from 1e6 to 1e8), hence 2e-5.
    """
    w = exudyn_frequencies(THETA, nominal, elements=16, gravity=False)["omega"]
    fe = fe_frequencies(THETA, nominal, elements=80, count=4)
    np.testing.assert_allclose(w, fe, rtol=2e-5)


def test_exudyn_converges_with_element_count(nominal):
    """Measured under gravity: 4 -> 16 elements moves omega1 by 3e-4, 8 -> 16 by 5e-6."""
    w4, w8, w16 = (exudyn_frequencies(THETA, nominal, elements=e)["omega"] for e in (4, 8, 16))
    np.testing.assert_allclose(w8, w16, rtol=2e-5)
    assert np.all(np.abs(w4 / w16 - 1) > np.abs(w8 / w16 - 1))
    assert np.abs(w4[0] / w16[0] - 1) > 1e-4


def test_static_state_holds_the_joints_and_matches_ours(nominal, derived_models):
    arm = build_arm(THETA, nominal, elements=8)
    solve_static(arm)  # checks the joint constraints, raises if violated
    u = arm.tip_deflections()
    # Exudyn (-3.1320, -0.7375) cm; ours n=4 (-3.1272, -0.7235): -0.15 % and -1.9 %
    z, _ = derived_models[4].equilibrium(THETA, nominal)
    ours = derived_models[4].tip_deflection(z, nominal)
    np.testing.assert_allclose(100 * u, [-3.1320, -0.7375], atol=2e-4)
    assert abs(ours[0] / u[0] - 1) < 0.005
    assert 0.005 < abs(ours[1] / u[1] - 1) < 0.03


def test_locked_frequencies_upper_bounds_decreasing_with_n(derived_models):
    """Rayleigh-Ritz at g = 0: ours above the FE values and decreasing with n, every mode."""
    rows = locked_table(derived_models, gravity=False)["rows"]
    errs = np.array([r["rel_error"][:2] for r in rows])
    assert np.all(errs > 0)
    assert np.all(np.diff(errs, axis=0) < 0)
    for r0, r1 in zip(rows[1:], rows[2:]):
        assert np.all(np.diff([r0["rel_error"], r1["rel_error"]], axis=0) < 0)


def test_locked_frequencies_with_gravity_converge_but_not_within_1pct_at_n4(locked_g):
    """The issue's '1 % at n = 4' fails: measured +1.16 % and +3.57 % (the finding)."""
    errs = np.array([r["rel_error"][:2] for r in locked_g["rows"]])
    assert np.all(errs > 0) and np.all(np.diff(errs, axis=0) < 0)
    n4 = next(r for r in locked_g["rows"] if r["n"] == 4)["rel_error"]
    assert 0.0105 < n4[0] < 0.0125
    assert 0.033 < n4[1] < 0.038
    np.testing.assert_allclose(locked_g["exudyn"][:2], [12.6507, 26.7819], rtol=2e-5)


def test_free_arm_frequencies_converge_slowly(derived_models):
    """Torque-free joints, g = 0: Exudyn 51.78, 129.87 rad/s; ours n=4 +16.6 %, +10.1 %."""
    t = free_table(derived_models)
    np.testing.assert_allclose(t["exudyn"][:2], [51.7823, 129.8689], rtol=1e-5)
    errs = np.array([r["rel_error"][:2] for r in t["rows"]])
    assert np.all(errs > 0) and np.all(np.diff(errs, axis=0) < 0)
    n4 = t["rows"][3]["rel_error"]
    assert 0.15 < n4[0] < 0.18 and 0.09 < n4[1] < 0.11


def test_release_short_window(derived_models, nominal):
    """0.3 s of the release (the CLI runs 2 s).  Measured, Exudyn 8 elements, dt = 1e-4:

    - theta1 - theta1(0) over 0-0.3 s: n=2 8.6 %, n=4 7.5 % (the rigid swing agrees);
    - u_e1 over 0-0.05 s: n=2 121 %, n=4 92 % (the deflections do not: the released
      arm's elastic frequencies are 17-40 % high in our basis);
    - our energy is conserved to < 1e-6 J and the joints stay joined in Exudyn.
    """
    models = {n: derived_models[n] for n in (2, 4)}
    res = release_comparison(models, t_end=0.3, elements=8, dt=1e-4,
                             windows=(0.05, 0.3), check_dt=False)
    ref = res["exudyn"]
    assert ref["t"][-1] == pytest.approx(0.3) and ref["u_e1"][0] == pytest.approx(-0.031320, abs=2e-6)
    e = {n: {w["window_s"]: w for w in errs} for n, errs in res["errors"].items()}
    for n in (2, 4):
        assert e[n][0.3]["theta1"] < 0.12
        assert 0.5 < e[n][0.05]["u_e1"] < 1.6
        assert res["ours"][n]["energy_drift"] < 1e-6
    assert e[4][0.05]["u_e1"] < e[2][0.05]["u_e1"]
    assert "| 4 | 0–0.05 s |" in format_check({"locked_gravity": locked_table(models),
                                               "locked_g0": locked_table(models, gravity=False),
                                               "free_g0": free_table(models), "release": res})


def test_history_errors_definition():
    t = np.linspace(0, 1, 101)
    ref = {"t": t, "u_e1": np.sin(t), "u_e2": np.cos(t), "theta1": t}
    same = history_errors(ref, ref, (0.5, 1.0))
    assert all(v == 0 for row in same for k, v in row.items() if k != "window_s")
    half = history_errors({**ref, "u_e1": 0.5 * np.sin(t)}, ref, (1.0,))[0]
    assert half["u_e1"] == pytest.approx(0.5)


def test_our_release_starts_at_the_static_state(derived_models, nominal):
    h = our_release(derived_models[2], nominal, t_end=0.01)
    np.testing.assert_allclose(100 * np.array([h["u_e1"][0], h["u_e2"][0]]), [-3.1061, -0.7195],
                               atol=1e-3)


def test_cli_bad_input_is_one_line_exit_2(capsys):
    from flexarm_runtime.cli import main
    for argv in (["--n-max", "0"], ["--elements", "1"], ["--t-end", "-1"], ["--n-max", "x"]):
        assert main(["exudyn-check", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error:")


def test_cli_frequency_tables_json(capsys):
    import json
    from flexarm_runtime.cli import main
    assert main(["exudyn-check", "--n-max", "2", "--no-release", "--elements", "8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["n"] for r in out["locked_gravity"]["rows"]] == [1, 2]
    assert out["locked_gravity"]["rows"][1]["rel_error"][0] == pytest.approx(0.0280, abs=5e-4)
    assert "release" not in out and out["figure"] is None


def test_loaded_basis_matches_exudyn_at_g0_and_isolates_the_gravity_model(tmp_path_factory):
    """The load-aware basis (derive.basis "loaded"), n = 2, measured against Exudyn:

    g = 0: < 0.003 % on modes 1-3, +0.38 % on mode 4 (so the clamped-free errors are
    the basis); gravity on: -0.08 %, +0.54 %, +0.34 %, +0.63 %
    and the same at n = 3..5: MODEL.md's gravity has no foreshortening, so no
    axial-force geometric stiffness (the Rayleigh-Ritz bound no longer holds: omega1 is low).
    """
    from flexarm_runtime.validate import model_for
    m = {2: model_for(2, "loaded", root=tmp_path_factory.mktemp("loaded"))}
    g0 = np.array(locked_table(m, gravity=False)["rows"][0]["rel_error"])
    assert np.all(np.abs(g0[:3]) < 1e-4) and 0.003 < g0[3] < 0.0045
    g = np.array(locked_table(m, gravity=True)["rows"][0]["rel_error"])
    np.testing.assert_allclose(g[:3], [-0.0008, 0.0054, 0.0034], atol=3e-4)
    free = free_table(m)["rows"][0]["rel_error"]
    assert abs(free[0]) < 1e-4 and 0.003 < free[1] < 0.006
