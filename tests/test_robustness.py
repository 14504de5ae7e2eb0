"""`flexarm robustness`: linear verdicts of the design F on the plant beside simulation."""
from __future__ import annotations

import json

import numpy as np
import pytest

from flexarm_runtime.cli import main
from flexarm_runtime.robustness import intervals, linear_map, robustness
from flexarm_runtime.sweep import Vary, parse_link

J_P = parse_link("J_p=m_p/4")


def test_design_payload_gives_the_requested_shift():
    # at the design arm the elastic poles were moved to S_e - 2: the largest real part is -2
    assert linear_map("3B", [{}])[0] == pytest.approx(-2.0, abs=1e-6)
    assert linear_map("3E", [{}])[0] == pytest.approx(-2.0, abs=1e-6)


def test_intervals():
    assert intervals([3, 1, 2, 4, 5], [True, False, True, False, True]) == [[2.0, 3.0], [5.0, 5.0]]
    assert intervals([1, 2], [False, False]) == []


def test_3b_verdicts_agree_point_by_point_over_physical_payloads(tmp_path):
    # 3B has no boundary for 0.5..12 kg (J_p = m_p/4): the linear closed loop stays stable
    # (its max real part first crosses zero near 24 kg, where the growth rate ~0.01/s is
    # too slow to show in a 10 s run), and every simulated run is captured.
    rep = robustness("3B", Vary("m_p", 0.5, 12.0, 6), [J_P], out=tmp_path, workers=2)
    assert rep["compared"] == 6
    assert all(r["linear"] == "stable" and r["outcome"] == "ok" for r in rep["points"])
    assert rep["agree"] == 6 and rep["stable_intervals"] == [[0.5, 12.0]]
    assert rep["zero_crossings"] == []
    assert (tmp_path / "robustness-3B-m_p.png").exists()


def test_3e_linear_boundary_matches_simulation_within_grid_spacing(tmp_path):
    # 3E's pole set loses stability at light payloads; the boundary lies near 2.57 kg
    vary = Vary("m_p", 2.0, 3.0, 5)
    spacing = (vary.stop - vary.start) / (vary.count - 1)
    rep = robustness("3E", vary, [J_P], out=tmp_path, workers=2, t_end=20.0)
    assert len(rep["zero_crossings"]) == 1
    crossing = rep["zero_crossings"][0]
    settled = [r["m_p"] for r in rep["points"] if r["settled"]]
    unsettled = [r["m_p"] for r in rep["points"] if not r["settled"]]
    sim_boundary = (max(unsettled) + min(settled)) / 2
    assert max(unsettled) < min(settled)              # one boundary in the simulation too
    assert abs(crossing - sim_boundary) <= spacing
    assert rep["agree_settled"] == rep["compared"] == 5
    assert rep["points"][0]["outcome"] == "unbounded"  # the lightest diverges outright


def test_cli_robustness_json(tmp_path, capsys):
    assert main(["robustness", "3B", "--vary", "m_p=3:5:3", "--link", "J_p=m_p/4",
                 "--out", str(tmp_path), "--json", "--no-simulate"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["case"] == "3B" and len(rep["points"]) == 3
    assert np.all(np.array([r["max_real"] for r in rep["points"]]) < 0)
    assert main(["robustness", "3B", "--vary", "m_p=3:5:3", "--vary", "EI2=1:2:2"]) == 2
