"""Finite-element reference for the locked-joint arm (issue 8, first part).

A planar Euler-Bernoulli frame model of the arm of MODEL.md with both joints
LOCKED at ``theta = (theta1, theta2)``:

- two-node frame elements, DOF ``(u, v, rotation)`` per node in the inertial
  frame (X down, Y horizontal), Hermite-cubic bending and linear axial shape
  functions, *consistent* mass matrices (the translational line mass rho acts
  in both directions; Euler-Bernoulli: no cross-section rotary inertia, as in
  MODEL.md's energies);
- axial deformation is CONSTRAINED away (MODEL.md has no longitudinal
  deformation): every element is inextensible, ``e . (d2 - d1) = 0`` along its
  axis, imposed exactly by projecting K and M onto the constraints' null space
  (orthonormal basis, so conditioning is kept); the axial (rigid-body) mass of
  the elements is kept in M.  A penalty ``EA = axial_factor * EI / L^2`` is
  available instead (``axial_factor=...``) but a stiff penalty costs accuracy;
- link 1 clamped at joint 1 (node 0: all three DOF removed; the hub inertia
  J1 plays no role when the joint is locked); links 1 and 2 share the joint-2
  node (a rigid joint at relative angle theta2: only the element direction
  turns); the motor ``m_h, J_h`` and the payload ``m_p, J_p`` are nodal
  masses and rotary inertias at joint 2 and at link 2's tip;
- **gravity is off** (g = 0, no geometric stiffness): the comparison is with
  the assumed-mode model evaluated with ``p.replace(g=0.0)``, whose static
  equilibrium is then q* = 0, i.e. ``z = (theta1, theta2, 0, ...)``.

Frequencies are ``sqrt(eig(K, M))`` in rad/s, computed with scipy.linalg.eigh
as the inverse problem ``M x = mu K x`` (mu = 1/omega^2) so that the lowest
modes are accurate to round-off despite the stiff element matrices.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh, null_space

from .params import ArmParams

__all__ = ["FrameFE", "element_matrices", "frame_chain", "arm_fe", "cantilever_fe",
           "fe_frequencies", "assumed_mode_frequencies", "validation_table", "format_table"]

DEFAULT_AXIAL_FACTOR = None  # None: inextensible elements (exact constraint)


def element_matrices(length: float, rho: float, EI: float, EA: float,
                     angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Global (6, 6) stiffness and consistent mass of one frame element.

    DOF order ``(u1, v1, r1, u2, v2, r2)`` along inertial X, Y and rotation;
    ``angle`` is the element axis measured from +X towards +Y (rad).
    """
    Le = float(length)
    k = np.zeros((6, 6))
    m = np.zeros((6, 6))
    ax, bd = [0, 3], [1, 2, 4, 5]
    k[np.ix_(ax, ax)] = EA / Le * np.array([[1.0, -1.0], [-1.0, 1.0]])
    k[np.ix_(bd, bd)] = EI / Le**3 * np.array([
        [12.0, 6 * Le, -12.0, 6 * Le],
        [6 * Le, 4 * Le**2, -6 * Le, 2 * Le**2],
        [-12.0, -6 * Le, 12.0, -6 * Le],
        [6 * Le, 2 * Le**2, -6 * Le, 4 * Le**2]])
    m[np.ix_(ax, ax)] = rho * Le / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    m[np.ix_(bd, bd)] = rho * Le / 420.0 * np.array([
        [156.0, 22 * Le, 54.0, -13 * Le],
        [22 * Le, 4 * Le**2, 13 * Le, -3 * Le**2],
        [54.0, 13 * Le, 156.0, -22 * Le],
        [-13 * Le, -3 * Le**2, -22 * Le, 4 * Le**2]])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # local = R @ global
    T = np.zeros((6, 6))
    T[:3, :3] = R
    T[3:, 3:] = R
    return T.T @ k @ T, T.T @ m @ T


@dataclass(frozen=True)
class FrameFE:
    """Assembled frame model: full K, M (3 DOF per node) and the clamped DOF."""

    K: np.ndarray
    M: np.ndarray
    nodes: np.ndarray  # (N, 2) undeformed (X, Y) positions, m
    clamped: tuple[int, ...]
    constraints: np.ndarray | None = None  # (c, 3N) rows C d = 0 (inextensible elements)

    @property
    def free(self) -> np.ndarray:
        return np.setdiff1d(np.arange(self.K.shape[0]), self.clamped)

    def modes(self, count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(omega (count,) rad/s ascending, shapes (3N, count) with clamped DOF = 0, M-normalised)."""
        f = self.free
        T = np.eye(f.size)
        if self.constraints is not None and len(self.constraints):
            T = null_space(self.constraints[:, f])
        K = T.T @ self.K[np.ix_(f, f)] @ T
        M = T.T @ self.M[np.ix_(f, f)] @ T
        dof = K.shape[0]
        count = dof if count is None else min(count, dof)
        mu, vec = eigh(M, K, subset_by_index=(dof - count, dof - 1))
        mu, vec = mu[::-1], vec[:, ::-1]
        vec = vec / np.sqrt(np.einsum("ij,ik,kj->j", vec, M, vec))
        shapes = np.zeros((self.K.shape[0], count))
        shapes[f] = T @ vec
        return 1.0 / np.sqrt(mu), shapes

    def frequencies(self, count: int | None = None) -> np.ndarray:
        """Natural frequencies, rad/s, ascending."""
        return self.modes(count)[0]


def frame_chain(links, bodies=None, clamp_start: bool = True) -> FrameFE:
    """Assemble a chain of straight links joined rigidly end to start.

    ``links``: sequence of ``(length, rho, EI, EA, angle, elements)``, the angle
    of each link's axis from +X (rad); ``EA=None`` makes the link inextensible
    (exact constraint, no axial stiffness).  Consecutive links share their end node.
    ``bodies``: ``{node_index: (mass, rotary_inertia)}`` nodal bodies; node
    indices count from 0 at the chain start; ``-1`` means the last node.
    """
    ne_total = sum(int(l[5]) for l in links)
    nn = ne_total + 1
    K = np.zeros((3 * nn, 3 * nn))
    M = np.zeros((3 * nn, 3 * nn))
    nodes = np.zeros((nn, 2))
    node, pos = 0, np.zeros(2)
    rows = []
    for length, rho, EI, EA, angle, ne in links:
        ne = int(ne)
        if ne < 1:
            raise ValueError(f"each link needs >= 1 element, got {ne}")
        Le = length / ne
        ke, me = element_matrices(Le, rho, EI, 0.0 if EA is None else EA, angle)
        step = Le * np.array([np.cos(angle), np.sin(angle)])
        for _ in range(ne):
            if EA is None:
                row = np.zeros(3 * nn)
                row[[3 * node, 3 * node + 1]] = -np.cos(angle), -np.sin(angle)
                row[[3 * node + 3, 3 * node + 4]] = np.cos(angle), np.sin(angle)
                rows.append(row)
            idx = np.arange(3 * node, 3 * node + 6)
            K[np.ix_(idx, idx)] += ke
            M[np.ix_(idx, idx)] += me
            pos = pos + step
            node += 1
            nodes[node] = pos
    for i, (mass, inertia) in (bodies or {}).items():
        i = i % nn
        M[3 * i, 3 * i] += mass
        M[3 * i + 1, 3 * i + 1] += mass
        M[3 * i + 2, 3 * i + 2] += inertia
    clamped = (0, 1, 2) if clamp_start else ()
    return FrameFE(K, M, nodes, clamped, np.array(rows) if rows else None)


def _ea(EI: float, L: float, axial_factor):
    return None if axial_factor is None else axial_factor * EI / L**2


def arm_fe(theta, p: ArmParams, elements: int = 80,
           axial_factor=DEFAULT_AXIAL_FACTOR) -> FrameFE:
    """FE model of the arm locked at ``theta = (theta1, theta2)`` rad, ``elements`` per link.

    Gravity is not modelled (g in ``p`` is ignored: no geometric stiffness).
    """
    th1, th2 = (float(t) for t in theta)
    links = [(p.L1, p.rho1, p.EI1, _ea(p.EI1, p.L1, axial_factor), th1, elements),
             (p.L2, p.rho2, p.EI2, _ea(p.EI2, p.L2, axial_factor), th1 + th2, elements)]
    bodies = {int(elements): (p.m_h, p.J_h), 2 * int(elements): (p.m_p, p.J_p)}
    return frame_chain(links, bodies)


def cantilever_fe(L: float, rho: float, EI: float, elements: int = 80, tip_mass: float = 0.0,
                  tip_inertia: float = 0.0, angle: float = 0.0,
                  axial_factor=DEFAULT_AXIAL_FACTOR) -> FrameFE:
    """A single clamped-free link (same element code), optionally with a tip body."""
    links = [(L, rho, EI, _ea(EI, L, axial_factor), angle, elements)]
    return frame_chain(links, {int(elements): (tip_mass, tip_inertia)})


def fe_frequencies(theta, p: ArmParams, elements: int = 80, count: int | None = None,
                   axial_factor=DEFAULT_AXIAL_FACTOR) -> np.ndarray:
    """Locked-joint FE natural frequencies of the arm at ``theta`` (rad), rad/s, g = 0."""
    return arm_fe(theta, p, elements, axial_factor).frequencies(count)


def assumed_mode_frequencies(model, theta, p: ArmParams) -> np.ndarray:
    """Assumed-mode locked-joint frequencies at ``theta`` (rad) with g = 0 (q* = 0), rad/s (2n,)."""
    z = np.zeros(model.k)
    z[:2] = np.asarray(theta, dtype=float)
    return model.locked_frequencies(z, p.replace(g=0.0))


def _model_for(n: int, tmp_root: str):
    """The compiled model for n: the committed/default one if current, else derived into tmp_root."""
    from .model import StaleModelError, load_model
    try:
        return load_model(n)
    except StaleModelError:
        from derive.codegen import derive_model
        derive_model(n, root=tmp_root)
        return load_model(n, root=tmp_root)


def validation_table(ns=range(1, 7), theta_deg=(90, 60), elements: int = 80,
                     gravity: bool = False, p: ArmParams | None = None,
                     modes: int = 4, models: dict | None = None) -> list[dict]:
    """Assumed-mode vs FE locked-joint frequencies at ``theta_deg`` for each n in ``ns``.

    Returns one row per n: ``{"n", "theta_deg", "elements", "am": [...], "fe": [...],
    "rel_error": [...]}`` for the first ``min(modes, 2n)`` modes, frequencies in
    rad/s, ``rel_error = am / fe - 1``.  Gravity is off (g = 0) in both models;
    ``gravity=True`` (geometric stiffness) is not implemented yet.  ``models``
    may map n to already loaded models; the others are loaded, or derived into a
    temporary folder (n = 6: ~15 s).
    """
    if gravity:
        raise NotImplementedError("FE reference with gravity (geometric stiffness) is not "
                                  "implemented; use gravity=False (g = 0 in both models)")
    p = p or ArmParams.nominal()
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    fe = fe_frequencies(theta, p, elements, count=modes)
    rows = []
    with tempfile.TemporaryDirectory(prefix="flexarm-fem-") as tmp:
        for n in ns:
            n = int(n)
            model = (models or {}).get(n) or _model_for(n, tmp)
            am = assumed_mode_frequencies(model, theta, p)[:modes]
            k = am.size
            rows.append({"n": n, "theta_deg": tuple(float(t) for t in theta_deg),
                         "elements": int(elements), "am": am.tolist(), "fe": fe[:k].tolist(),
                         "rel_error": (am / fe[:k] - 1.0).tolist()})
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`validation_table` rows: AM frequency (rad/s) and error per mode."""
    if not rows:
        return ""
    m = max(len(r["am"]) for r in rows)
    fe = max((r["fe"] for r in rows), key=len)
    head = "| n | " + " | ".join(f"ω{j + 1} AM (rad/s) | err{j + 1}" for j in range(m)) + " |"
    sep = "|---|" + "---:|---:|" * m
    lines = [f"Locked joints at θ = {rows[0]['theta_deg']} deg, g = 0; FE reference: "
             f"{rows[0]['elements']} frame elements per link.", "", head, sep]
    lines.append("| FE | " + " | ".join(f"{fe[j]:.4f} | —" if j < len(fe) else " | "
                                        for j in range(m)) + " |")
    for r in rows:
        cells = []
        for j in range(m):
            if j < len(r["am"]):
                cells.append(f"{r['am'][j]:.4f} | {100 * r['rel_error'][j]:+.2f} %")
            else:
                cells.append("— | —")
        lines.append(f"| {r['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
