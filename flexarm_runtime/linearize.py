"""The thesis's linear design models as python-control ``StateSpace`` systems.

* ``kind="inverse"``: (A_tilde, B_tilde) of (3.23), the inverse-controlled arm
  linearised at the static equilibrium z* of theta*, with tracking gains
  (default those of the poles -10, -10 +- 10j);
* ``kind="plant"``: (A, B) of (5.22), the plant at z* with the servo-compensator.

State (2k + 2): (dz, dz_dot, w) = (dtheta1, dtheta2, dq11 .. dq2n, dtheta1_dot, ...,
dq2n_dot, w1, w2); inputs u1, u2; outputs the state (C = I, D = 0).
"""
from __future__ import annotations

import warnings

import control
import numpy as np

from .command import tracking_gains
from .params import ArmParams

__all__ = ["KINDS", "THETA_STAR", "TRACKING_POLES", "state_names", "linearize", "damping",
           "design_for", "linear_report"]

KINDS = ("inverse", "plant")
THETA_STAR = (np.pi / 2, np.pi / 3)
TRACKING_POLES = (-10.0, -10 + 10j, -10 - 10j)


def state_names(n: int) -> list[str]:
    """Names of the 2k + 2 states for n modes per link."""
    z = ["dtheta1", "dtheta2"] + [f"dq{i}{j}" for i in (1, 2) for j in range(1, n + 1)]
    return z + [f"{s}_dot" for s in z] + ["w1", "w2"]


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")


def linearize(model, kind: str, p: ArmParams, theta_star=THETA_STAR, gains=None) -> control.StateSpace:
    """The linear model of ``kind`` at the equilibrium of ``theta_star`` (rad) for arm ``p``."""
    _check_kind(kind)
    z_star, _ = model.equilibrium(np.asarray(theta_star, float), p)
    if kind == "inverse":
        G0, G1, G2 = gains if gains is not None else tracking_gains(TRACKING_POLES)
        A, B = model.linearize_inverse(z_star, p, G0, G1, G2)
    else:
        if gains is not None:
            raise ValueError("gains apply to kind='inverse' only")
        A, B = model.linearize_plant(z_star, p)
    names = state_names(model.n)
    nx = A.shape[0]
    return control.ss(A, B, np.eye(nx), np.zeros((nx, 2)), states=names, outputs=names,
                      inputs=["u1", "u2"], name=f"flexarm_{kind}_n{model.n}")


def damping(A) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(wn rad/s, zeta, poles) of the square matrix A via control.damp; zeta nan at a pole at 0."""
    A = np.asarray(A, float)
    sys = control.ss(A, np.zeros((A.shape[0], 1)), np.eye(A.shape[0]), np.zeros((A.shape[0], 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        wn, zeta, poles = control.damp(sys, doprint=False)
    return np.asarray(wn), np.asarray(zeta), np.asarray(poles, complex)


def design_for(model, kind: str, p: ArmParams, theta_star=THETA_STAR):
    """The thesis's stabiliser design of that kind (default options, as in the cases)."""
    from .stabilizer import design_inverse_stabiliser, design_plant_stabiliser
    _check_kind(kind)
    if kind == "inverse":
        return design_inverse_stabiliser(model, p, np.asarray(theta_star, float),
                                         tracking_gains(TRACKING_POLES), tracking_poles=TRACKING_POLES)
    return design_plant_stabiliser(model, p, np.asarray(theta_star, float))


def _finite(x):
    return [None if not np.isfinite(v) else float(v) for v in x]


def _poles_block(A) -> dict:
    wn, zeta, poles = damping(A)
    return {"eigenvalues": [[float(v.real), float(v.imag)] for v in poles],
            "wn": _finite(wn), "zeta": _finite(zeta)}


def linear_report(model, kind: str, p: ArmParams, theta_star=THETA_STAR,
                  closed_loop: bool = False) -> dict:
    """Everything ``flexarm linearize`` prints, as a JSON-ready dict."""
    sys = linearize(model, kind, p, theta_star)
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    out = {"kind": kind, "n": model.n, "theta_star_deg": [float(np.degrees(t)) for t in theta_star],
           "states": state_names(model.n), "A_shape": list(A.shape), "B_shape": list(B.shape),
           "A": A.tolist(), "B": B.tolist(), "open_loop": _poles_block(A)}
    if closed_loop:
        d = design_for(model, kind, p, theta_star)
        out["F_shape"] = list(d.F.shape)
        out["F"] = np.asarray(d.F).tolist()
        out["closed_loop"] = _poles_block(d.A - d.B @ d.F)
        out["closed_loop"]["method"] = d.method
        out["closed_loop"]["requested"] = [[float(complex(v).real), float(complex(v).imag)]
                                           for v in d.requested]
    return out
