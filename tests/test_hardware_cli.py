"""Hardware settings from the command line, and the limit search of `flexarm robustness`."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexarm_runtime import hardware_sweep
from flexarm_runtime.hardware import Hardware
from flexarm_runtime.hardware_sweep import hardware_limit, with_setting

FLEXARM = str(Path(sys.executable).with_name("flexarm"))


def _run(*args):
    return subprocess.run([FLEXARM, *args], capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("args, says", [
    (["simulate", "3A", "--torque-limit", "1,2,3"], "--torque-limit expects T or T1,T2"),
    (["simulate", "3A", "--control-rate", "1500"], "whole multiple of 1000 Hz"),
    (["simulate", "3A", "--noise-theta", "1e-4"], "need an observer"),
    (["simulate", "3A", "--delay", "1", "--control-rate", "1000"], "delay must be between 0 and 64"),
    (["robustness", "3A", "--vary", "delay=0:1e-5"], "--vary expects delay=START:STOP:COUNT"),
    (["robustness", "3A", "--vary", "delay=0:1e-5:3", "--vary", "m_p=1:2:3"], "exactly one --vary"),
])
def test_bad_hardware_input_is_one_line_exit_2(args, says):
    r = _run(*args)
    assert r.returncode == 2
    assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_simulate_with_hardware_reports_it(tmp_path):
    r = _run("simulate", "3A", "--t-end", "0.05", "--control-rate", "20000", "--delay", "1.5e-4",
             "--motor-lag", "1e-3", "--torque-limit", "0.5", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["hardware"] == {"control_rate_hz": 20000.0, "torque_limit": [0.5, 0.5],
                               "motor_lag": 0.001, "delay": 0.00015}
    assert max(out["u_m"]) <= 0.5


def test_with_setting_changes_one_thing_and_validates():
    hw = Hardware(sample_rate=10_000.0)
    assert with_setting(hw, "delay", 3e-4).delay == 3e-4
    assert with_setting(Hardware(observer="kalman"), "noise_theta", 1e-5).sensors.noise_theta == 1e-5
    with pytest.raises(ValueError, match="need an observer"):
        with_setting(hw, "noise_theta", 1e-5)
    assert with_setting(hw, "control_rate", 23_700.0).sample_rate == 24_000.0   # whole kHz
    with pytest.raises(ValueError, match="unknown hardware setting 'foo'; allowed: delay"):
        with_setting(hw, "foo", 1.0)
    with pytest.raises(ValueError, match="delay must be between"):
        with_setting(hw, "delay", 1.0)


def test_limit_search_brackets_the_threshold(monkeypatch):
    """The grid, then bisection, against a verdict with a known threshold (no simulation)."""
    threshold = 3.3e-6
    calls = []

    def fake(task):
        hw = task[2]
        calls.append(hw.delay)
        return ("ok", 5.0, None) if hw.delay <= threshold else ("unbounded", None, 1.0)

    monkeypatch.setattr(hardware_sweep, "_verdict", fake)
    rep = hardware_limit("3B", "delay", [0, 2e-6, 4e-6, 8e-6], Hardware(), refine=4)
    lo, hi = rep["bracket"]
    assert lo <= threshold < hi and hi - lo == pytest.approx(2e-6 / 16)
    assert rep["limit"] == lo and len(calls) == 4 + 4
    # rates: lower is more severe, so the grid runs from high to low
    monkeypatch.setattr(hardware_sweep, "_verdict",
                        lambda t: ("ok", 1.0, None) if t[2].sample_rate >= 42_000 else ("ok", None, None))
    rep = hardware_limit("3B", "control_rate", [10_000, 100_000, 50_000, 20_000], Hardware(), refine=3)
    assert [r["value"] for r in rep["rows"]][0] == 100_000.0
    assert rep["bracket"][0] >= 42_000 > rep["bracket"][1]
    # the mildest value failing: no limit
    monkeypatch.setattr(hardware_sweep, "_verdict", lambda t: ("unbounded", None, 0.1))
    assert hardware_limit("3B", "motor_lag", [0, 1e-3], Hardware())["limit"] is None


def test_sweep_runs_every_point_on_the_requested_hardware(tmp_path):
    r = _run("sweep", "3A", "--vary", "m_p=3:5:2", "--t-end", "0.05", "--control-rate", "20000",
             "--torque-limit", "0.3", "--workers", "1", "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "sweep-3A.csv").read_text().splitlines()
    header = rows[0].split(",")
    for line in rows[1:]:
        row = dict(zip(header, line.split(",")))
        assert float(row["u_m_1"]) == 0.3 and float(row["u_m_2"]) <= 0.3
