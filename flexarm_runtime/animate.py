"""Animation of a run: the deformed arm moving, drawn from the modal coordinates.

The model reports only tip deflections, so the shape of each link is rebuilt
here from the modal coordinates q (``trajectory.z[:, 2:]``) with the run's basis
(clamped-free mode shapes of MODEL.md, or the loaded basis's tip-body modes),
normalised so that int_0^L phi_j^2 dx = L
(the normalisation is integrated in :mod:`.shapes`, by Gauss-Legendre quadrature, not taken
from the derivation).  Geometry (MODEL.md): a point x of link 1 sits at
R(theta1) (x, w1(x)); of link 2 at p_tip1 + R(a2) (x, w2(x)) with
a2 = theta1 + w1'(L1) + theta2.  X points down, so the picture shows Y to the
right and -X up.

Deflections are drawn exaggerated by a factor K: the picture uses K q in
place of q (deflections and tip slopes scaled, joint angles true).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .shapes import CLAMPED_FREE, ModeShapes, basis_ratios, mode_shapes  # noqa: F401 (re-exported)

__all__ = ["ModeShapes", "mode_shapes", "basis_ratios", "arm_points", "tip_deflections",
           "frame_indices", "write_animation"]


def _rot(a, x, w):
    return x * np.cos(a) - w * np.sin(a), x * np.sin(a) + w * np.cos(a)


def arm_points(z, p, n: int, exaggerate: float = 1.0, points: int = 41,
               ratios=CLAMPED_FREE) -> dict:
    """Points of the deformed arm for one state z (k,), in the frame (X down, Y horizontal), m.

    Returns ``link1``/``link2`` (points, 2) arrays of (X, Y), ``tip1``, ``tip2`` (2,) and the
    local deflections ``w1``, ``w2`` (points,) along each link (unexaggerated).
    ``ratios``: the basis's tip bodies per link (:func:`basis_ratios`).
    """
    s1, s2 = mode_shapes(n, *ratios[0]), mode_shapes(n, *ratios[1])
    z = np.asarray(z, float)
    q1, q2 = z[2:2 + n], z[2 + n:2 + 2 * n]
    xi = np.linspace(0.0, 1.0, points)
    w1, w2 = s1.phi(xi) @ q1, s2.phi(xi) @ q2
    slope1 = (s1.dphi(1.0) @ q1)[0] / p.L1
    K = float(exaggerate)
    X1, Y1 = _rot(z[0], p.L1 * xi, K * w1)
    a2 = z[0] + K * slope1 + z[1]
    X2, Y2 = _rot(a2, p.L2 * xi, K * w2)
    X2, Y2 = X2 + X1[-1], Y2 + Y1[-1]
    return {"link1": np.column_stack([X1, Y1]), "link2": np.column_stack([X2, Y2]),
            "tip1": np.array([X1[-1], Y1[-1]]), "tip2": np.array([X2[-1], Y2[-1]]),
            "w1": w1, "w2": w2}


def tip_deflections(z, n: int, ratios=CLAMPED_FREE) -> np.ndarray:
    """(N, 2) tip deflections w_i(L_i) rebuilt from the modal coordinates of z (N, k)."""
    z = np.atleast_2d(np.asarray(z, float))
    e1, e2 = mode_shapes(n, *ratios[0]).phi(1.0)[0], mode_shapes(n, *ratios[1]).phi(1.0)[0]
    return np.column_stack([z[:, 2:2 + n] @ e1, z[:, 2 + n:2 + 2 * n] @ e2])


def frame_indices(t, fps: float) -> np.ndarray:
    """Sample indices of the frames: times t0, t0 + 1/fps, ... up to the run's end (nearest sample)."""
    t = np.asarray(t, float)
    count = int(np.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(count) / fps
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    return np.where(np.abs(t[prev] - times) <= np.abs(t[idx] - times), prev, idx)


def write_animation(result, path, exaggerate: float = 10.0, fps: float = 25.0, dpi: int = 80) -> Path:
    """Write the GIF of ``result`` (a SimulationResult) atomically to ``path``; return the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    path = Path(path)
    tr, p, n = result.trajectory, result.plant, result.n
    ratios = basis_ratios(n, getattr(result, "basis", "clamped-free"))
    idx = frame_indices(tr.t, fps)
    reach = p.L1 + p.L2
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.set_aspect("equal")
    lim = 1.1 * reach
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_xlabel("Y (m)")
    ax.set_ylabel("-X (m)  (gravity down)")
    ax.grid(alpha=0.3)
    ax.plot([0], [0], "s", color="k", ms=9, label="joint 1")
    (l1,) = ax.plot([], [], "-", color="C0", lw=3, label="link 1")
    (l2,) = ax.plot([], [], "-", color="C1", lw=3, label="link 2")
    (motor,) = ax.plot([], [], "o", color="k", ms=9, label="motor (joint 2)")
    (payload,) = ax.plot([], [], "D", color="C3", ms=9, label="payload")
    stamp = ax.text(0.02, 0.96, "", transform=ax.transAxes, va="top", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"case {result.case.id}: {result.case.title}\n"
                 f"deflections exaggerated x{exaggerate:g}", fontsize=9)

    def draw(i):
        j = idx[i]
        pts = arm_points(tr.z[j], p, n, exaggerate, ratios=ratios)
        # screen: horizontal Y, vertical -X
        l1.set_data(pts["link1"][:, 1], -pts["link1"][:, 0])
        l2.set_data(pts["link2"][:, 1], -pts["link2"][:, 0])
        motor.set_data([pts["tip1"][1]], [-pts["tip1"][0]])
        payload.set_data([pts["tip2"][1]], [-pts["tip2"][0]])
        stab = " stabiliser on" if tr.stabiliser[j] else ""
        stamp.set_text(f"t = {tr.t[j]:6.2f} s{stab}\n"
                       f"tips {100 * tr.tip[j, 0]:+.2f}, {100 * tr.tip[j, 1]:+.2f} cm")
        return l1, l2, motor, payload, stamp

    anim = FuncAnimation(fig, draw, frames=len(idx), blit=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
