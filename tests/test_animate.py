"""`flexarm animate`: shapes rebuilt from the modal coordinates, a GIF with the expected frames."""
from __future__ import annotations

import numpy as np
import pytest

from flexarm_runtime import cli
from flexarm_runtime.animate import arm_points, frame_indices, mode_shapes, tip_deflections


@pytest.fixture(scope="module")
def run3b():
    from flexarm_runtime.simulate import simulate
    return simulate("3B", t_end=3.0, compare=False)


def test_mode_shapes_follow_model_md():
    s = mode_shapes(3)
    xg, wg = np.polynomial.legendre.leggauss(100)
    xi = 0.5 * (xg + 1)
    phi = s.phi(xi)
    np.testing.assert_allclose(0.5 * wg @ (phi * phi), np.ones(3), rtol=1e-10)
    np.testing.assert_allclose(0.5 * (wg * phi[:, 0]) @ phi[:, 1], 0.0, atol=1e-10)  # orthogonal
    np.testing.assert_allclose(np.abs(s.phi(1.0)[0]), 2.0, rtol=1e-10)              # |phi(L)| = 2
    np.testing.assert_allclose(s.phi(0.0)[0], 0.0, atol=1e-12)                      # clamped
    np.testing.assert_allclose(s.dphi(0.0)[0], 0.0, atol=1e-12)
    h = 1e-6                                                                          # dphi is phi'
    np.testing.assert_allclose(s.dphi(0.4)[0], (s.phi(0.4 + h) - s.phi(0.4 - h))[0] / (2 * h),
                               rtol=1e-6)


def test_rebuilt_tip_deflection_equals_the_models(run3b):
    tr = run3b.trajectory
    assert np.max(np.abs(tr.tip)) > 1e-2      # the run does deflect the links
    np.testing.assert_allclose(tip_deflections(tr.z, run3b.n), tr.tip, rtol=0, atol=1e-9)
    j = len(tr.t) // 2
    pts = arm_points(tr.z[j], run3b.plant, run3b.n)
    np.testing.assert_allclose([pts["w1"][-1], pts["w2"][-1]], tr.tip[j], atol=1e-9)


def test_arm_geometry(nominal):
    z = np.array([np.pi / 2, np.pi / 3, 0, 0, 0, 0])
    pts = arm_points(z, nominal, 2)
    np.testing.assert_allclose(pts["tip1"], [0.0, nominal.L1], atol=1e-12)      # horizontal, +Y
    a2 = np.pi / 2 + np.pi / 3
    np.testing.assert_allclose(pts["tip2"], [nominal.L2 * np.cos(a2), nominal.L1 + nominal.L2 * np.sin(a2)],
                               atol=1e-12)
    # a deflection: link 1 tip moves by w1(L1) perpendicular to the link, K times when exaggerated
    z[2] = 0.01
    for K in (1.0, 10.0):
        p = arm_points(z, nominal, 2, exaggerate=K)
        w = 0.01 * mode_shapes(2).phi(1.0)[0, 0]
        np.testing.assert_allclose(p["tip1"], [-K * w, nominal.L1], atol=1e-12)
        np.testing.assert_allclose(p["link2"][0], p["tip1"], atol=1e-12)


def test_frame_indices():
    t = np.arange(0, 1.0005, 0.001)
    idx = frame_indices(t, 4)
    np.testing.assert_allclose(t[idx], [0, 0.25, 0.5, 0.75, 1.0], atol=1e-12)


def test_cli_writes_gif_with_expected_frames(tmp_path, capsys):
    from PIL import Image
    out = tmp_path / "sub" / "arm.gif"
    assert cli.main(["animate", "3B", "--out", str(out), "--t-end", "0.5", "--fps", "4",
                     "--exaggerate", "20"]) == 0
    stdout = capsys.readouterr().out
    assert f"wrote {out}" in stdout and "x20" in stdout
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3               # t = 0, 0.25, 0.5
        assert im.info["duration"] == 250
    assert [p.name for p in out.parent.iterdir()] == ["arm.gif"]  # no temp left behind


@pytest.mark.parametrize("extra, word", [
    (["--out", "arm.png"], ".gif"), (["--fps", "0"], "--fps"), (["--fps", "inf"], "--fps"),
    (["--exaggerate", "-1"], "--exaggerate"), (["--t-end", "0"], "--t-end"),
    (["--n", "0"], "--n"), (["--set", "m_p=-3"], "m_p"), (["--params", "nope.toml"], "--params")])
def test_cli_bad_input_exit_2_nothing_written(tmp_path, capsys, monkeypatch, extra, word):
    monkeypatch.chdir(tmp_path)
    argv = ["animate", "3B", "--out", "arm.gif", *extra]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and word in err
    assert list(tmp_path.iterdir()) == []


def test_loaded_basis_shapes_rebuild_the_model_tips():
    """With the loaded basis the rebuilt tip deflections equal the compiled model's, per link."""
    from flexarm_runtime.animate import basis_ratios
    from flexarm_runtime.simulate import simulate
    r = simulate("3A", t_end=0.5, basis="loaded")
    ratios = basis_ratios(2, "loaded")
    assert ratios[0] != ratios[1] != (0.0, 0.0)
    tr = r.trajectory
    np.testing.assert_allclose(tip_deflections(tr.z, 2, ratios), tr.tip, rtol=0, atol=1e-9)
    assert np.max(np.abs(tip_deflections(tr.z, 2) - tr.tip)) > 1e-4   # the clamped-free shapes differ
