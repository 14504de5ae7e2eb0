"""The `flexarm` command line (INTERFACE.md), run as a subprocess.

The commands are started two at a time (this machine has 2 cores; each is mostly import time,
~1.5 s) by one module fixture and checked one by one.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexarm_runtime.cases import all_cases
from flexarm_runtime.simulate import simulate

FLEXARM = str(Path(sys.executable).with_name("flexarm"))
INTERFACE_KEYS = {"case", "n", "outcome", "thd_m", "u_m", "ue_m", "the_m", "t_switch", "t_settle",
                  "wall_s"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

BAD_INPUTS = {
    "unknown case": ["simulate", "3Z"],
    "unknown parameter": ["simulate", "3B", "--set", "foo=1"],
    "non-numeric value": ["simulate", "3B", "--set", "m_p=abc"],
    "negative mass": ["simulate", "3B", "--set", "m_p=-1"],
    "set without value": ["simulate", "3B", "--set", "m_p"],
    "zero t-end": ["simulate", "3B", "--t-end", "0"],
    "negative t-end": ["simulate", "3B", "--t-end", "-3"],
    "n zero": ["simulate", "3B", "--n", "0"],
    "missing generated model": ["simulate", "3B", "--n", "7"],
}


def _start(args, cwd):
    return subprocess.Popen([FLEXARM, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """Every command of this module, run two at a time; name -> (rc, out, err, dir)."""
    root = tmp_path_factory.mktemp("cli")
    jobs = {"cases": (["cases"], None), "cases json": (["cases", "--json"], None),
            "3B json": (["simulate", "3B", "--json"], None),
            "3B out": (["simulate", "3B", "--out", str(root / "out3b")], root / "out3b")}
    for name, args in BAD_INPUTS.items():
        out = root / name.replace(" ", "_")
        jobs[name] = ([*args, "--out", str(out)], out)
    results, items = {}, list(jobs.items())
    for i in range(0, len(items), 2):
        procs = {name: (_start(args, root), out) for name, (args, out) in items[i:i + 2]}
        for name, (proc, out) in procs.items():
            so, se = proc.communicate(timeout=300)
            results[name] = (proc.returncode, so, se, out)
    return results


@pytest.fixture(scope="module")
def summary_3b():
    return simulate("3B").summary()


def test_cases_lists_all_13(cli_runs):
    rc, out, err, _ = cli_runs["cases"]
    assert rc == 0, err
    ids = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert ids == list(all_cases())
    assert set(ids) == {"3A", "3B", "3C", "3D", "3E", "3F", "4A", "4B", "4C", "5A", "5A0", "5B",
                        "5C"}
    rc, out, err, _ = cli_runs["cases json"]
    assert rc == 0 and set(json.loads(out)) == set(ids)


def test_simulate_json_is_one_object_with_the_library_numbers(cli_runs, summary_3b):
    """stdout is exactly one JSON object with INTERFACE.md's keys and the numbers of
    simulate('3B').summary() (all but wall_s; the run is deterministic, rel 1e-12)."""
    rc, out, err, _ = cli_runs["3B json"]
    assert rc == 0, err
    obj = json.loads(out)                      # fails on anything but one JSON document
    assert isinstance(obj, dict) and len(out.strip().splitlines()) == 1
    assert INTERFACE_KEYS <= set(obj)
    assert obj["case"] == "3B" and obj["n"] == 2 and obj["outcome"] == "ok"
    assert set(obj) == set(summary_3b)
    for key, val in summary_3b.items():
        if key == "wall_s":
            assert isinstance(obj[key], (int, float)) and obj[key] >= 0
        elif isinstance(val, (list, float)):
            np.testing.assert_allclose(obj[key], val, rtol=1e-12)
        else:
            assert obj[key] == val, key


def test_simulate_out_writes_csv_json_png(cli_runs, summary_3b):
    """--out DIR: 3B.csv (header t_s, theta1_rad, ...; one row per trajectory sample, values as
    the library's trajectory), 3B.json (the summary, wall_s optional), 3B.png (PNG signature, non-trivial size)."""
    rc, out, err, folder = cli_runs["3B out"]
    assert rc == 0, err
    tr = simulate("3B").trajectory
    with open(folder / "3B.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[:5] == ["t_s", "theta1_rad", "theta2_rad", "theta_c1_rad", "theta_c2_rad"]
    assert {"q11", "q12", "q21", "q22", "tip1_m", "tip2_m", "u1_Nm", "u2_Nm"} <= set(header)
    assert body.shape == (len(tr.t), len(header))
    col = {name: body[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["t_s"], tr.t, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(col["theta1_rad"], tr.z[:, 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(col["u2_Nm"], tr.u[:, 1], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(col["tip1_m"], tr.tip[:, 0], rtol=1e-8, atol=1e-12)
    data = json.loads((folder / "3B.json").read_text())
    assert INTERFACE_KEYS - {"wall_s"} <= set(data)   # the file may leave timing out
    for key in ("thd_m", "u_m", "ue_m", "the_m", "t_switch", "t_settle"):
        np.testing.assert_allclose(data[key], summary_3b[key], rtol=1e-12)
    png = (folder / "3B.png").read_bytes()
    assert png[:8] == PNG_SIGNATURE and len(png) > 10_000
    # further files (extra figures) are allowed; no temporary files left behind
    names = {p.name for p in folder.iterdir()}
    assert {"3B.csv", "3B.json", "3B.png"} <= names
    assert not [n for n in names if n.startswith(".") or "tmp" in n], names


@pytest.mark.parametrize("name", list(BAD_INPUTS))
def test_bad_input_exit_2_one_line(cli_runs, name):
    """Exit status 2, exactly one line on stderr, no traceback, nothing on stdout, and (with
    --out) nothing written."""
    rc, out, err, folder = cli_runs[name]
    assert rc == 2, (rc, err)
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and err.strip()
    assert out == ""
    assert not folder.exists() or not any(folder.iterdir())


def test_missing_model_message_says_how_to_make_it(cli_runs):
    """INTERFACE.md: a missing generated model says so and how to make it."""
    err = cli_runs["missing generated model"][2]
    assert "n=7" in err and "make derive N=7" in err
