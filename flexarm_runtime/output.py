"""Write a run's files: time series (CSV), figures (JSON), thesis-style figure (PNG).

Every file is written to a temporary name and renamed into place, so an
interrupted run never leaves a half-written file behind.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .simulate import SimulationResult

__all__ = ["atomic_write", "save_figure", "write_result", "timeseries_table"]


def atomic_write(path: Path, data: bytes | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data.encode() if isinstance(data, str) else data)
    os.replace(tmp, path)
    return path


def timeseries_table(result: SimulationResult) -> tuple[list[str], np.ndarray]:
    """Column names (with units) and the (N, columns) array of the CSV.

    A switching instant appears twice, with the stabiliser flag 0 then 1: the
    torque jumps there, and both values belong to the record.
    """
    tr = result.trajectory
    n = result.n
    names = (["t_s", "theta1_rad", "theta2_rad", "theta_c1_rad", "theta_c2_rad"]
             + [f"q{i}{j}" for i in (1, 2) for j in range(1, n + 1)]
             + ["tip1_m", "tip2_m", "u1_Nm", "u2_Nm", "stabiliser"])
    data = np.column_stack([tr.t, tr.z[:, :2], tr.theta_c, tr.z[:, 2:], tr.tip, tr.u,
                            tr.stabiliser.astype(float)])
    return names, data


def _without_timing(summary: dict) -> dict:
    out = {k: v for k, v in summary.items() if k != "wall_s"}
    if "complete" in out:
        out["complete"] = _without_timing(out["complete"])
    return out


def write_result(result: SimulationResult, out_dir: Path, stem: str | None = None) -> dict:
    """Write ``<stem>.csv``, ``<stem>.json`` and ``<stem>.png`` into out_dir; return their paths."""
    from .plots import case_figure
    out_dir = Path(out_dir)
    stem = stem or result.case.id
    names, data = timeseries_table(result)
    lines = [",".join(names)] + [",".join(f"{v:.9g}" for v in row) for row in data]
    paths = {"csv": atomic_write(out_dir / f"{stem}.csv", "\n".join(lines) + "\n"),
             # the file holds what the run computed, not how long it took: byte-identical reruns
             "json": atomic_write(out_dir / f"{stem}.json",
                                  json.dumps(_without_timing(result.summary()), indent=1) + "\n")}
    paths["png"] = save_figure(case_figure(result), out_dir / f"{stem}.png")
    return paths


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure atomically as PNG and close it."""
    import matplotlib.pyplot as plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
