"""--basis reaches every simulated point of `flexarm sweep` and the linear map of `robustness`."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from flexarm_runtime import ArmParams
from flexarm_runtime.robustness import linear_map
from flexarm_runtime.simulate import simulate

FLEXARM = str(Path(sys.executable).with_name("flexarm"))


def test_sweep_uses_the_requested_basis(tmp_path):
    r = subprocess.run([FLEXARM, "sweep", "3B", "--vary", "m_p=3:5:2", "--t-end", "3",
                        "--basis", "loaded", "--workers", "1", "--json", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["basis"] == "loaded"
    rows = (tmp_path / "sweep-3B.csv").read_text().splitlines()
    header = rows[0].split(",")
    first = dict(zip(header, rows[1].split(",")))
    base = ArmParams.nominal().replace(m_p=3.0)
    loaded = simulate("3B", plant=base, t_end=3.0, basis="loaded", compare=False).metrics
    free = simulate("3B", plant=base, t_end=3.0, compare=False).metrics
    assert float(first["u_m_1"]) == loaded["u_m"][0] != free["u_m"][0]


def test_linear_map_differs_between_bases():
    pts = [{"m_p": 1.0, "J_p": 0.25}]          # off the design point (there both give -2)
    a = linear_map("3E", pts)[0]
    b = linear_map("3E", pts, basis="loaded")[0]
    assert np.isfinite(a) and np.isfinite(b) and abs(a - b) > 1e-3
