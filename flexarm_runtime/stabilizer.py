"""Linear stabilisers by pole assignment (python-control), designed once per case.

* chapter 3/4 (3.20)-(3.24): ``A_tilde, B_tilde`` of the inverse-controlled arm at z*;
  the six tracking poles S_theta are kept and the elastic set S_e is moved
  (shifted left, or placed at a given set);
* chapter 5 (5.20)-(5.23): the plant linearised at z* with a servo-compensator;
  every eigenvalue keeps its imaginary part and its real part goes to
  ``-|Re| - shift`` (a shift per mode group), or LQR as the fallback.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import hashlib
import os
import tempfile
import warnings

import numpy as np
from scipy.optimize import linear_sum_assignment

from .build import cache_dir
from .command import characteristic
from .model import Model
from .params import ArmParams

__all__ = ["pole_mismatch", "StabiliserDesign", "design_inverse_stabiliser", "design_plant_stabiliser"]


@dataclass(frozen=True)
class StabiliserDesign:
    """A designed stabiliser: gain ``F`` (2, 2k+2) for the linear model ``(A, B)`` at ``z_star``.

    ``requested`` are the poles asked for (empty for LQR), ``method`` says how F was made.
    """

    F: np.ndarray
    A: np.ndarray
    B: np.ndarray
    z_star: np.ndarray
    u_star: np.ndarray
    requested: np.ndarray
    method: str
    info: dict = field(default_factory=dict)

    @property
    def open_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A - self.B @ self.F)

    @property
    def gain_norm(self) -> float:
        """Largest absolute entry of F."""
        return float(np.max(np.abs(self.F)))


def pole_mismatch(got, want) -> float:
    """Largest relative distance between two pole sets, paired optimally (multisets)."""
    got, want = np.asarray(got, complex), np.asarray(want, complex)
    if got.shape != want.shape:
        return np.inf
    cost = np.abs(got[:, None] - want[None, :]) / np.maximum(1.0, np.abs(want[None, :]))
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def _cached_gain(kind: str, arrays, compute) -> np.ndarray:
    """F from ``compute()``, cached on disk under the sha256 of the design's inputs.

    The design is deterministic in (A, B, poles or weights) and python-control's
    version; caching it spares a run the ~1 s import of python-control.
    """
    from importlib.metadata import version
    h = hashlib.sha256(f"{kind} control={version('control')}".encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.shape).encode() + str(a.dtype).encode() + a.tobytes())
    path = cache_dir() / "designs" / f"{kind}_{h.hexdigest()[:24]}.npy"
    if path.exists():
        return np.load(path)
    F = np.asarray(compute(), dtype=float)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npy")
    with os.fdopen(fd, "wb") as fh:
        np.save(fh, F)
    os.replace(tmp, path)
    return F


def _place(A, B, poles) -> np.ndarray:
    """control.place, then a check that eig(A - B F) really is the requested set."""
    def compute():
        import control  # only on a cache miss: it costs ~1 s at start-up
        with warnings.catch_warnings():
            # YT's "convergence" is about the robustness objective, not the placement itself.
            warnings.filterwarnings("ignore", message="Convergence was not reached")
            return control.place(A, B, poles)

    F = _cached_gain("place", (A, B, np.asarray(poles, dtype=complex)), compute)
    got = np.linalg.eigvals(A - B @ F)
    want = np.asarray(poles, dtype=complex)
    if pole_mismatch(got, want) > 1e-6:
        raise RuntimeError(f"pole placement missed: asked {want}, got {got}")
    return F


def design_inverse_stabiliser(model: Model, p: ArmParams, theta_star, gains, *,
                              shift: float = 2.0, elastic_poles=None,
                              tracking_poles=(-10.0, -10 + 10j, -10 - 10j)) -> StabiliserDesign:
    """Stabiliser of (3.23)-(3.24) for the inverse-controlled arm with parameters ``p``.

    Parameters
    ----------
    gains : (G0, G1, G2), each (2,)
        Tracking-error gains (diagonals) the linearisation is made with.
    shift : float
        Elastic eigenvalues r_e go to r_e - shift (thesis case B: 2) ...
    elastic_poles : sequence of complex, optional
        ... unless given explicitly (case E), one per elastic eigenvalue (4n).
    """
    z_star, u_star = model.equilibrium(theta_star, p)
    A, B = model.linearize_inverse(z_star, p, *gains)
    s_theta = np.repeat(np.roots(characteristic(tracking_poles)), 2)
    eig = np.linalg.eigvals(A)
    # S_e: the 4n eigenvalues nearest the imaginary axis (the undamped elastic modes);
    # the six others are the tracking poles S_theta.
    order = np.argsort(np.abs(eig.real))
    s_e = eig[order[: len(eig) - 6]]
    if elastic_poles is None:
        s_ef = s_e - shift
    else:
        s_ef = np.asarray([complex(x) for x in elastic_poles])
        if len(s_ef) != len(s_e):
            raise ValueError(f"elastic_poles must have {len(s_e)} entries (4n), got {len(s_ef)}")
    requested = np.concatenate([s_theta, s_ef])
    F = _place(A, B, requested)
    return StabiliserDesign(F=F, A=A, B=B, z_star=z_star, u_star=u_star, requested=requested,
                            method="place", info={"S_e": s_e, "S_ef": s_ef})


def design_plant_stabiliser(model: Model, p: ArmParams, theta_star, *, shift_rigid: float = 2.0,
                            shift_elastic: float = 2.0, method: str = "place",
                            lqr_weights=None) -> StabiliserDesign:
    """Stabiliser (5.22)-(5.23) u = u* - F dx for the plant with parameters ``p``.

    ``method="place"``: eigenvalue lambda -> -|Re lambda| - shift + j Im lambda, with
    ``shift_rigid`` for the 2 + 4 slow (servo and rigid) eigenvalues and
    ``shift_elastic`` for the 4n elastic ones.  ``method="lqr"``: ``control.lqr``
    with ``lqr_weights = (Q, R)`` (default Q = I, R = 1e-4 I).
    """
    z_star, u_star = model.equilibrium(theta_star, p)
    A, B = model.linearize_plant(z_star, p)
    if method == "lqr":
        Q, R = lqr_weights if lqr_weights is not None else (np.eye(A.shape[0]), 1e-4 * np.eye(2))

        def compute():
            import control
            return control.lqr(A, B, Q, R)[0]

        F = _cached_gain("lqr", (A, B, np.asarray(Q, float), np.asarray(R, float)), compute)
        return StabiliserDesign(F=np.asarray(F), A=A, B=B, z_star=z_star, u_star=u_star,
                                requested=np.array([]), method="lqr", info={"Q": Q, "R": R})
    if method != "place":
        raise ValueError(f"method must be 'place' or 'lqr', got {method!r}")
    eig = np.linalg.eigvals(A)
    order = np.argsort(np.abs(eig))
    n_slow = 6
    shifts = np.empty(len(eig))
    shifts[order[:n_slow]] = shift_rigid
    shifts[order[n_slow:]] = shift_elastic
    requested = -np.abs(eig.real) - shifts + 1j * eig.imag
    requested = np.where(np.abs(requested.imag) < 1e-9, requested.real, requested)
    F = _place(A, B, requested)
    return StabiliserDesign(F=F, A=A, B=B, z_star=z_star, u_star=u_star, requested=requested,
                            method="place", info={"shift_rigid": shift_rigid,
                                                  "shift_elastic": shift_elastic})
