"""Figures of a run, exactly as INTERFACE.md defines them, in the thesis's units."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Trajectory", "compute_metrics", "SETTLE_ANGLE", "SETTLE_TIP"]

#: t_settle: |theta - theta*| < 0.5 deg and tips within 1 mm of their static values.
SETTLE_ANGLE = np.radians(0.5)
SETTLE_TIP = 1e-3


@dataclass
class Trajectory:
    """Samples of a closed-loop run (N points).

    t (N,) s; z, zd (N, k) rad, m-scaled modal coordinates; theta_c, theta_c_d (N, 2);
    u (N, 2) N m; tip (N, 2) m; stabiliser (N,) bool.  ``peaks`` holds maxima
    measured between samples (the sampled adaptive phase), same keys as the metrics.
    """

    t: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    theta_c: np.ndarray
    theta_c_d: np.ndarray
    u: np.ndarray
    tip: np.ndarray
    stabiliser: np.ndarray
    outcome: str = "ok"
    t_unbounded: float | None = None
    t_switch: float | None = None
    peaks: dict = field(default_factory=dict)

    @staticmethod
    def concatenate(parts: list["Trajectory"], **kw) -> "Trajectory":
        cat = {name: np.concatenate([getattr(p, name) for p in parts])
               for name in ("t", "z", "zd", "theta_c", "theta_c_d", "u", "tip", "stabiliser")}
        peaks = {}
        for p in parts:
            for key, val in p.peaks.items():
                peaks[key] = np.maximum(peaks.get(key, 0), val)
        return Trajectory(**cat, peaks=peaks, **kw)


def _peak(traj: Trajectory, key: str, values: np.ndarray) -> np.ndarray:
    m = np.max(np.abs(values), axis=0) if len(values) else np.zeros(2)
    return np.maximum(m, traj.peaks.get(key, 0))


def _settle_time(traj: Trajectory, theta_star, tip_star):
    if traj.outcome != "ok":
        return None
    ok = (np.all(np.abs(traj.z[:, :2] - theta_star) < SETTLE_ANGLE, axis=1)
          & np.all(np.abs(traj.tip - tip_star) < SETTLE_TIP, axis=1))
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(traj.t[0] if bad.size == 0 else traj.t[min(bad[-1] + 1, len(ok) - 1)])


def _r(x, digits=9):
    """Round to fixed significant digits so metrics are stable across tiny float noise."""
    if x is None:
        return None
    if np.ndim(x):
        return [_r(v, digits) for v in x]
    x = float(x)
    return 0.0 if x == 0 else float(f"{x:.{digits}g}")


def compute_metrics(traj: Trajectory, theta_star, tip_star) -> dict:
    """thd_m (deg/s), u_m (N m), ue_m (cm), the_m (deg), t_switch, t_settle (s), outcome."""
    thd = np.degrees(_peak(traj, "thd_m", traj.zd[:, :2]))
    return {
        "outcome": "ok" if traj.outcome == "ok" else "unbounded",
        "thd_m": _r(thd),
        "u_m": _r(_peak(traj, "u_m", traj.u)),
        "ue_m": _r(100 * _peak(traj, "ue_m", traj.tip)),
        "the_m": _r(np.degrees(_peak(traj, "the_m", traj.z[:, :2] - traj.theta_c))),
        "t_switch": _r(traj.t_switch),
        "t_settle": _r(_settle_time(traj, np.asarray(theta_star), np.asarray(tip_star))),
        "t_unbounded": _r(traj.t_unbounded),
    }
