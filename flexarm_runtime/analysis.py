"""Why a closed loop grows: frozen-time linearisation along a trajectory.

For a loop x' = f(x, p) (:mod:`.loops`), J(t) = df/dx at the states of a reference
trajectory.  The largest real part of eig J(t) is the local growth rate.  To
see which terms drive a difference between two laws (the simplified inversion
of chapter 4 against the complete one), the eigenvalue lambda of the
reference loop with the largest real part is perturbed to first order by the
difference of Jacobians, split by the state block whose column it acts on:

    d lambda ~= sum_blocks  w^H dJ[:, block] v[block] / (w^H v).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["FrozenSpectrum", "frozen_spectrum", "growth_attribution"]


@dataclass
class FrozenSpectrum:
    t: np.ndarray           # (N,) s
    max_real: np.ndarray    # (N,) 1/s, largest real part of eig J(t) (elastic and rigid)
    jacobians: list         # J(t) (nx, nx) per time


def _jac_fun(loop):
    return ca.Function("J", [loop.x, loop.p], [ca.jacobian(loop.ode, loop.x)])


def frozen_spectrum(loop, P: np.ndarray, times: np.ndarray, states: np.ndarray,
                    keep=False) -> FrozenSpectrum:
    """Largest Re eig of df/dx at each (time, state) row of ``states`` (N, nx)."""
    J = _jac_fun(loop)
    mats, max_re = [], []
    for x in states:
        A = np.array(J(x, P))
        max_re.append(np.max(np.linalg.eigvals(A).real))
        if keep:
            mats.append(A)
    return FrozenSpectrum(np.asarray(times), np.asarray(max_re), mats)


def growth_attribution(J_ref: np.ndarray, J_other: np.ndarray, blocks: dict) -> dict:
    """First-order shift of the reference's most unstable eigenvalue, per column block.

    Parameters
    ----------
    J_ref, J_other : ndarray (nx, nx)
    blocks : dict name -> slice of the state
    Returns a dict with the reference eigenvalue, the exact eigenvalue of
    J_other nearest to it, the first-order shift contributed by each block, and
    (exactly) the largest real part when only that block's columns are changed.
    """
    lam, V = np.linalg.eig(J_ref)
    lamL, W = np.linalg.eig(J_ref.T)
    i = int(np.argmax(lam.real))
    v = V[:, i]
    w = W[:, int(np.argmin(np.abs(lamL - lam[i])))]
    dJ = J_other - J_ref
    denom = w @ v
    parts = {}
    for name, sl in blocks.items():
        M = np.zeros_like(dJ)
        M[:, sl] = dJ[:, sl]
        parts[name] = complex(w @ M @ v / denom)
    exact = {}
    for name, sl in blocks.items():
        M = J_ref.copy()
        M[:, sl] = J_other[:, sl]
        exact[name] = float(np.max(np.linalg.eigvals(M).real))
    other = np.linalg.eigvals(J_other)
    return {"reference": complex(lam[i]), "max_real_with_block_only": exact,
            "other_nearest": complex(other[np.argmin(np.abs(other - lam[i]))]),
            "other_max_real": float(np.max(other.real)),
            "shift_by_block": parts}
