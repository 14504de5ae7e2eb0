"""`flexarm sweep`: the same metrics as simulate(), pool == Dask, interrupt + resume, safe --link."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexarm_runtime import ArmParams
from flexarm_runtime.cli import main
from flexarm_runtime.simulate import simulate
from flexarm_runtime.sweep import (PAIR_METRICS, SCALAR_METRICS, Vary, make_points, parse_link,
                                   parse_vary, read_table, run_sweep, sweep_plots)

FLEXARM = str(Path(sys.executable).with_name("flexarm"))
J_P = parse_link("J_p=m_p/4")


def test_sweep_equals_simulate(tmp_path):
    res = run_sweep("3B", [Vary("m_p", 3.0, 5.0, 3)], [J_P], out=tmp_path, workers=2)
    assert not res.interrupted and res.computed == 3
    _, rows = read_table(res.path)        # what the file says, read back
    assert [r["m_p"] for r in rows] == [3.0, 4.0, 5.0]
    for row in rows:
        plant = ArmParams.nominal().replace(m_p=row["m_p"], J_p=row["m_p"] / 4)
        assert row["J_p"] == plant.J_p
        m = simulate("3B", plant=plant).metrics
        assert row["outcome"] == m["outcome"] == "ok"
        for name in PAIR_METRICS:
            assert [row[f"{name}_1"], row[f"{name}_2"]] == m[name]
        for name in SCALAR_METRICS:
            assert row[name] == m[name]
    # the payload matters: the peak torques differ from point to point
    assert len({r["u_m_1"] for r in rows}) == 3


def test_local_pool_and_dask_give_identical_tables(tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = [Vary("m_p", 2.0, 7.0, 6)]
    pool = run_sweep("3B", grid, [J_P], out=tmp_path / "pool", workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = run_sweep("3B", grid, [J_P], out=tmp_path / "dask",
                         scheduler=cluster.scheduler_address, chunk_size=2)
    assert dask.computed == pool.computed == 6
    assert dask.path.read_bytes() == pool.path.read_bytes()


def test_interrupt_then_resume_equals_one_run(tmp_path):
    grid, links = [Vary("m_p", 2.0, 6.0, 5)], [J_P]
    whole = run_sweep("3B", grid, links, out=tmp_path / "whole", workers=1)
    part = run_sweep("3B", grid, links, out=tmp_path / "part", workers=1, chunk_size=1,
                     stop_after=2)
    assert part.interrupted and len(part.rows) == 2
    _, kept = read_table(part.path)
    assert [r["point"] for r in kept] == [0, 1]   # what finished is on disk
    again = run_sweep("3B", grid, links, out=tmp_path / "part", workers=2, resume=True)
    assert (again.skipped, again.computed, again.interrupted) == (2, 3, False)
    assert again.path.read_bytes() == whole.path.read_bytes()


def test_resume_reruns_points_whose_values_differ_and_truncated_lines(tmp_path):
    grid, links = [Vary("m_p", 2.0, 6.0, 5)], [J_P]
    whole = run_sweep("3B", grid, links, out=tmp_path, workers=1)
    good = whole.path.read_text()
    lines = good.splitlines(keepends=True)
    lines[2] = lines[2].replace("3.0,0.75", "3.5,0.875", 1)     # point 1: other values
    damaged = "".join(lines[:-1]) + lines[-1][:20]               # point 4: cut mid-line
    whole.path.write_text(damaged)
    again = run_sweep("3B", grid, links, out=tmp_path, workers=1, resume=True)
    assert (again.skipped, again.computed) == (3, 2)
    assert again.path.read_text() == good


@pytest.mark.parametrize("expr", ["__import__('os').system('true')", "m_p.__class__", "abs(m_p)",
                                  "m_p if m_p else 1", "[m_p][0]", "'m_p'", "m_p < 2", "lambda: 1",
                                  "m_p; 1", "foo * 2", "J_p / 2", "m_p // 2", "m_p % 2", "True",
                                  "1j * m_p", ""])
def test_link_rejects_unsafe_or_bad_expressions(expr):
    with pytest.raises(ValueError, match="--link"):
        parse_link(f"J_p={expr}")


def test_link_accepts_arithmetic_and_evaluates_it():
    ln = parse_link("J_p=(m_p + 1)**2 / 4 - -0.5*L2")
    assert ln.names == ("L2", "m_p")
    assert ln.evaluate({"m_p": 3.0, "L2": 0.8}) == pytest.approx(16 / 4 + 0.4)
    with pytest.raises(ValueError, match="finite|division"):
        parse_link("J_p=1/(m_p-3)").evaluate({"m_p": 3.0})


def test_grid_and_monte_carlo_points():
    cols, pts = make_points([parse_vary("m_p=1:2:2"), parse_vary("EI2=400:500:3")], [J_P])
    assert cols == ["m_p", "EI2", "J_p"] and len(pts) == 6
    assert pts[1] == {"m_p": 1.0, "EI2": 450.0, "J_p": 0.25}
    _, a = make_points([parse_vary("m_p=2:8", need_count=False)], [J_P], samples=20, seed=7)
    _, b = make_points([parse_vary("m_p=2:8", need_count=False)], [J_P], samples=20, seed=7)
    _, c = make_points([parse_vary("m_p=2:8", need_count=False)], [J_P], samples=20, seed=8)
    assert a == b and a != c
    x = np.array([p["m_p"] for p in a])
    assert np.all((x >= 2) & (x <= 8)) and x.std() > 1
    expected = np.random.default_rng(7).uniform([2.0], [8.0], size=(20, 1))[:, 0]
    assert np.array_equal(x, expected)
    with pytest.raises(ValueError, match="point 0.*m_p"):
        make_points([parse_vary("m_p=-1:2:3")])


def test_plots_for_one_and_two_varied_parameters(tmp_path):
    res = run_sweep("3B", [Vary("m_p", 3.0, 5.0, 2), Vary("EI2", 450.0, 550.0, 2)], [J_P],
                    out=tmp_path, workers=1)
    paths = sweep_plots(res, ["m_p", "EI2"], tmp_path)
    assert [p.name for p in paths] == ["sweep-3B-m_p-EI2.png"]
    paths += sweep_plots(res, ["m_p"], tmp_path)
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BAD = {"no count": ["--vary", "m_p=1:2"], "not numbers": ["--vary", "m_p=a:b:3"],
       "unknown name": ["--vary", "foo=1:2:3"], "no equals": ["--vary", "m_p"],
       "zero count": ["--vary", "m_p=1:2:0"], "unsafe link": ["--vary", "m_p=1:2:3", "--link",
                                                               "J_p=__import__('os')"],
       "non-physical": ["--vary", "m_p=-1:2:3"], "no vary": [],
       "linked twice": ["--vary", "m_p=1:2:3", "--link", "m_p=J_p*4"]}


@pytest.mark.parametrize("name", BAD)
def test_bad_sweep_input_is_one_line_usage_error(name, tmp_path, capsys):
    assert main(["sweep", "3B", *BAD[name], "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not any(tmp_path.iterdir())


def test_bad_vary_exits_2_with_one_line_from_the_shell(tmp_path):
    p = subprocess.run([FLEXARM, "sweep", "3B", "--vary", "m_p=1:2:x"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "COUNT" in p.stderr and "Traceback" not in p.stderr
