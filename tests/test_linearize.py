"""Linear design models as control.StateSpace, `flexarm linearize`, the pole map and <CASE>-poles.png."""
from __future__ import annotations

import json

import control
import numpy as np
import pytest

from flexarm_runtime import cli
from flexarm_runtime.command import tracking_gains
from flexarm_runtime.linearize import damping, design_for, state_names
from flexarm_runtime.stabilizer import pole_mismatch

THETA = np.array([np.pi / 2, np.pi / 3])


def test_inverse_statespace_is_linearize_inverse(model2, nominal):
    sys = model2.linearize("inverse", nominal)
    assert isinstance(sys, control.StateSpace)
    z_star, _ = model2.equilibrium(THETA, nominal)
    A, B = model2.linearize_inverse(z_star, nominal, *tracking_gains((-10, -10 + 10j, -10 - 10j)))
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B, B)
    np.testing.assert_array_equal(sys.C, np.eye(14))
    np.testing.assert_array_equal(sys.D, np.zeros((14, 2)))
    assert sys.state_labels == state_names(2) == sys.output_labels
    assert sys.state_labels[:6] == ["dtheta1", "dtheta2", "dq11", "dq12", "dq21", "dq22"]
    assert sys.state_labels[6] == "dtheta1_dot" and sys.state_labels[-2:] == ["w1", "w2"]
    # other gains and another theta* give another model
    other = model2.linearize("inverse", nominal, theta_star=(0.5, 0.2),
                             gains=tracking_gains((-5, -5 + 5j, -5 - 5j)))
    assert not np.allclose(other.A, A)


def test_plant_statespace_is_linearize_plant(model2, nominal):
    sys = model2.linearize("plant", nominal.replace(m_p=3.0))
    z_star, _ = model2.equilibrium(THETA, nominal.replace(m_p=3.0))
    A, B = model2.linearize_plant(z_star, nominal.replace(m_p=3.0))
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B, B)
    with pytest.raises(ValueError, match="kind"):
        model2.linearize("open", nominal)


@pytest.mark.parametrize("kind", ["inverse", "plant"])
def test_closed_loop_has_the_requested_poles(model2, nominal, kind):
    d = design_for(model2, kind, nominal)
    got = np.linalg.eigvals(d.A - d.B @ d.F)
    assert pole_mismatch(got, d.requested) < 1e-6
    # requested set: open-loop imaginary parts kept, every real part moved left
    open_ = np.linalg.eigvals(d.A)
    assert np.max(got.real) < -1.9 and np.max(open_.real) > -1e-6


def test_shifted_elastic_poles_have_damping_two_over_modulus(model2, nominal):
    d = design_for(model2, "inverse", nominal)
    wn, zeta, poles = damping(d.A - d.B @ d.F)
    elastic = np.abs(poles.real + 2.0) < 1e-6
    assert elastic.sum() == 8           # 4n elastic eigenvalues, shifted from the axis to -2
    np.testing.assert_allclose(zeta[elastic], 2.0 / np.abs(poles[elastic]), rtol=1e-9)
    np.testing.assert_allclose(wn, np.abs(poles), rtol=1e-12)
    # open loop: undamped elastic modes
    _, zeta0, poles0 = damping(d.A)
    assert np.all(np.abs(zeta0[np.abs(poles0.real) < 1e-6]) < 1e-9)


def test_cli_json_is_one_object_matching_the_model(model2, nominal, capsys):
    assert cli.main(["linearize", "--kind", "plant", "--closed-loop", "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    rep = json.loads(out)
    z_star, _ = model2.equilibrium(THETA, nominal)
    A, B = model2.linearize_plant(z_star, nominal)
    np.testing.assert_array_equal(np.array(rep["A"]), A)
    np.testing.assert_array_equal(np.array(rep["B"]), B)
    assert rep["A_shape"] == [14, 14] and rep["B_shape"] == [14, 2]
    for block in ("open_loop", "closed_loop"):
        eig = rep[block]["eigenvalues"]
        assert len(eig) == 14 and all(len(e) == 2 for e in eig)
        assert len(rep[block]["wn"]) == len(rep[block]["zeta"]) == 14
    cl = np.array([complex(*e) for e in rep["closed_loop"]["eigenvalues"]])
    req = np.array([complex(*e) for e in rep["closed_loop"]["requested"]])
    assert pole_mismatch(cl, req) < 1e-6
    np.testing.assert_allclose(rep["closed_loop"]["wn"], np.abs(cl), rtol=1e-12)
    # the servo integrators sit at 0: zeta undefined -> null, not NaN
    assert None in rep["open_loop"]["zeta"]


def test_cli_text_output(capsys):
    assert cli.main(["linearize", "--closed-loop"]) == 0
    out = capsys.readouterr().out
    assert "A: 14 x 14, B: 14 x 2" in out
    assert "open loop" in out and "closed loop A - B F" in out
    assert out.count("j ") >= 28  # 14 eigenvalue rows per block


@pytest.mark.parametrize("argv", [["linearize", "--kind", "open"], ["linearize", "--n", "0"],
                                  ["linearize", "--params", "/nonexistent/x.toml"]])
def test_cli_bad_input(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_pole_map_draws_open_x_and_closed_o():
    from flexarm_runtime.plots import pole_map
    open_p = np.array([1j, -1j, 0.0])
    closed = np.array([-2 + 1j, -2 - 1j, -3.0])
    fig = pole_map(open_p, closed, "t")
    lines = {ln.get_marker(): ln for ln in fig.axes[0].get_lines() if ln.get_marker() in ("x", "o")}
    np.testing.assert_array_equal(lines["x"].get_xdata(), open_p.real)
    np.testing.assert_array_equal(lines["x"].get_ydata(), open_p.imag)
    np.testing.assert_array_equal(lines["o"].get_xdata(), closed.real)
    np.testing.assert_array_equal(lines["o"].get_ydata(), closed.imag)
    assert fig.axes[0].get_title() == "t"


def test_simulate_out_writes_pole_map(tmp_path, capsys):
    from PIL import Image
    assert cli.main(["simulate", "3B", "--t-end", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    png = tmp_path / "3B-poles.png"
    assert f"wrote {png}" in out
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["3B-poles.png", "3B.csv", "3B.json", "3B.png"]


def test_every_subcommand_help_has_description_and_example(capsys):
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert {"params", "linearize", "animate", "simulate"} <= set(sub.choices)
    for name, p in sub.choices.items():
        assert p.description and len(p.description) > 20, name
        assert p.epilog and "flexarm " + name in p.epilog, name
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    top = capsys.readouterr().out
    for name in sub.choices:
        assert name in top
