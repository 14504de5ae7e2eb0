"""State observers for a controller that reads only the sensors (:mod:`.sensors`).

The gain is designed on the plant linearised at the terminal state z* (joints
free, torques u*), discretised with a zero-order hold at the controller's
sample period T:  ``xi[k+1] = Ad xi[k] + Bd du[k]``,  ``y = C xi``.  In the loop
(:mod:`.digital`) the estimate is predicted with the *nonlinear* model and
corrected with this constant gain, python-control's predictor form:

    x_hat[k+1] = Phi(x_hat[k], u[k]) + L (y[k] - C x_hat[k])

so near z* the estimation error obeys ``e[k+1] = (Ad - L C) e[k]``.

* ``"luenberger"``: ``eig(Ad - L C) = exp(s_i T)`` for continuous poles s_i
  (default :func:`default_observer_poles`), by ``control.place``;
* ``"kalman"``: the steady-state filter ``control.dlqe`` with process noise
  entering as torque (G = Bd, covariance sigma_u^2 I) plus a small white
  disturbance on every state, and the sensors' variances (:meth:`Sensors.effective_variance`);
* ``"ekf"``: an extended Kalman filter with the same noise model: the gain is
  recomputed every sample from the Jacobian of the model at the estimate and the
  applied torque (:mod:`.digital`), starting from the steady-state covariance at z*.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import warnings

import numpy as np
from scipy.linalg import expm

from .sensors import Sensors, output_matrix
from .stabilizer import pole_mismatch

__all__ = ["ObserverDesign", "plant_linearisation", "discretise", "default_observer_poles",
           "design_observer", "OBSERVERS"]

OBSERVERS = ("luenberger", "kalman", "ekf")


@dataclass(frozen=True)
class ObserverDesign:
    """Gain ``L`` (2k, 4) for the discrete model (Ad, Bd, C) at period T (s)."""

    kind: str
    L: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    T: float
    requested: np.ndarray = field(default_factory=lambda: np.array([]))
    #: Kalman filters: process covariance per sample (2k, 2k), sensor covariance (4, 4) and
    #: the steady-state prior covariance at z* (2k, 2k); None for Luenberger.
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    P: np.ndarray | None = None

    @property
    def error_poles(self) -> np.ndarray:
        """eig(Ad - L C): the estimation error's discrete poles."""
        return np.linalg.eigvals(self.Ad - self.L @ self.C)


def plant_linearisation(model, z_star, p) -> tuple[np.ndarray, np.ndarray]:
    """A (2k, 2k), B (2k, 2) of the free plant at (z*, zd = 0, u*): x = (z - z*, zd)."""
    A5, B5 = model.linearize_plant(z_star, p)   # (5.22) carries the servo states after x
    k2 = 2 * model.k
    return A5[:k2, :k2], B5[:k2]


def discretise(A, B, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation (the block-matrix exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * T, B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def default_observer_poles(A: np.ndarray, zeta: float = 0.7, omega_min: float = 300.0) -> np.ndarray:
    """One continuous pole per plant eigenvalue lambda: magnitude max(|lambda|, w_min), damping zeta.

    Slow (rigid, gravity) eigenvalues get ``omega_min`` rad/s, spread by 5 % per
    repeat so no pole is asked for more often than the four sensors allow.
    """
    eig = np.linalg.eigvals(A)           # pairs +-j w (or +-a) of equal magnitude
    poles = []
    for i, w in enumerate(np.sort(np.abs(eig))[::2]):
        w = max(w, omega_min * (1 + 0.05 * i))
        poles += [complex(-zeta * w, w * np.sqrt(1 - zeta**2)),
                  complex(-zeta * w, -w * np.sqrt(1 - zeta**2))]
    return np.asarray(poles)


def design_observer(kind: str, model, p, z_star, T: float, sensors: Sensors | None = None, *,
                    poles=None, torque_sigma: float = 1.0, state_sigma: float = 1e-6) -> ObserverDesign:
    """Observer gain for the arm ``p`` linearised at ``z_star``, sample period ``T`` (s).

    Parameters
    ----------
    kind : {"luenberger", "kalman", "ekf"}
    poles : array_like of complex, optional
        Continuous-time error poles (2k) for ``"luenberger"``.
    torque_sigma : float
        Kalman: standard deviation of the torque disturbance per sample, N m.
    state_sigma : float
        Kalman: small white disturbance on every state per sample (model error).
    """
    if kind not in OBSERVERS:
        raise ValueError(f"observer must be one of {OBSERVERS}, got {kind!r}")
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"sample period T must be > 0 s, got {T!r}")
    sensors = sensors or Sensors()
    A, B = plant_linearisation(model, z_star, p)
    Ad, Bd = discretise(A, B, T)
    C = output_matrix(model, p)
    import control  # noqa: PLC0415 -- ~1 s import, only when an observer is designed
    if kind == "luenberger":
        s = default_observer_poles(A) if poles is None else np.asarray(poles, complex)
        if s.shape != (A.shape[0],):
            raise ValueError(f"observer poles must have {A.shape[0]} entries (2k), got {s.shape}")
        want = np.exp(s * T)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Convergence was not reached")
            L = np.asarray(control.place(Ad.T, C.T, want)).T
        got = np.linalg.eigvals(Ad - L @ C)
        if pole_mismatch(got, want) > 1e-6:
            raise RuntimeError(f"observer placement missed: asked {want}, got {got}")
        return ObserverDesign(kind, L, Ad, Bd, C, T, requested=want)
    n = A.shape[0]
    G = np.hstack([Bd, np.eye(n)])
    QN = np.diag([torque_sigma**2] * 2 + [state_sigma**2] * n)
    RN = np.diag(sensors.effective_variance())
    L, P, _ = control.dlqe(Ad, G, C, QN, RN)
    return ObserverDesign(kind, np.asarray(L), Ad, Bd, C, T, Q=G @ QN @ G.T, R=RN,
                          P=np.asarray(P))
