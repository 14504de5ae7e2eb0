"""Finite-element reference for the locked-joint arm (issue 8).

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
- gravity is selectable: off (``gravity=False``, the default) or on, as the
  geometric stiffness of the loaded static state: with the joints locked at
  theta, each element carries the axial force of the gravity load outboard of
  its midpoint, ``N = g M_out cos(angle)`` (tension > 0; M_out the line and
  nodal masses beyond the midpoint), and adds the frame element's geometric
  stiffness ``N / (30 Le) [[36, 3Le, -36, 3Le], ...]`` in its transverse DOF.
  The prestress is computed on the undeformed geometry (the static deflections
  are a few cm on metres and are not fed back).  The axial part ``N / Le`` of
  the geometric stiffness is irrelevant here: the elements are inextensible.
  The assumed-mode comparison (:mod:`.validate`) uses g = 0 and q* = 0, or
  the full gravity Hessian at the static equilibrium z*.

Frequencies are ``sqrt(eig(K, M))`` in rad/s, computed with scipy.linalg.eigh
as the inverse problem ``M x = mu K x`` (mu = 1/omega^2) so that the lowest
modes are accurate to round-off despite the stiff element matrices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh, null_space

from .params import ArmParams

__all__ = ["FrameFE", "element_matrices", "geometric_stiffness", "frame_chain", "arm_fe",
           "cantilever_fe", "fe_frequencies"]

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


def geometric_stiffness(length: float, axial_force: float, angle: float) -> np.ndarray:
    """Global (6, 6) geometric stiffness of one frame element under axial force N (tension > 0).

    Consistent (Hermite-cubic) form in the transverse DOF ``(v1, r1, v2, r2)``:
    ``N / (30 Le) [[36, 3Le, -36, 3Le], [3Le, 4Le^2, -3Le, -Le^2], [-36, -3Le, 36, -3Le],
    [3Le, -Le^2, -3Le, 4Le^2]]``; ``angle`` as in :func:`element_matrices`.
    """
    Le, N = float(length), float(axial_force)
    kg = np.zeros((6, 6))
    bd = [1, 2, 4, 5]
    kg[np.ix_(bd, bd)] = N / (30.0 * Le) * np.array([
        [36.0, 3 * Le, -36.0, 3 * Le],
        [3 * Le, 4 * Le**2, -3 * Le, -Le**2],
        [-36.0, -3 * Le, 36.0, -3 * Le],
        [3 * Le, -Le**2, -3 * Le, 4 * Le**2]])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.zeros((6, 6))
    T[:3, :3] = R
    T[3:, 3:] = R
    return T.T @ kg @ T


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


def frame_chain(links, bodies=None, clamp_start: bool = True, g: float = 0.0) -> FrameFE:
    """Assemble a chain of straight links joined rigidly end to start.

    ``links``: sequence of ``(length, rho, EI, EA, angle, elements)``, the angle
    of each link's axis from +X (rad); ``EA=None`` makes the link inextensible
    (exact constraint, no axial stiffness).  Consecutive links share their end node.
    ``bodies``: ``{node_index: (mass, rotary_inertia)}`` nodal bodies; node
    indices count from 0 at the chain start; ``-1`` means the last node.
    ``g``: gravity along +X (m/s^2); if > 0, every element gets the geometric
    stiffness of the axial force its outboard weight puts in it (clamped start,
    free end: the weight of everything beyond the element's midpoint).
    """
    ne_total = sum(int(l[5]) for l in links)
    nn = ne_total + 1
    K = np.zeros((3 * nn, 3 * nn))
    M = np.zeros((3 * nn, 3 * nn))
    nodes = np.zeros((nn, 2))
    node, pos = 0, np.zeros(2)
    rows, elements = [], []  # elements: (node, Le, rho, angle)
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
            elements.append((node, Le, rho, angle))
            pos = pos + step
            node += 1
            nodes[node] = pos
    nodal = np.zeros(nn)
    for i, (mass, inertia) in (bodies or {}).items():
        i = i % nn
        nodal[i] += mass
        M[3 * i, 3 * i] += mass
        M[3 * i + 1, 3 * i + 1] += mass
        M[3 * i + 2, 3 * i + 2] += inertia
    if g:
        if not clamp_start:
            raise ValueError("gravity's geometric stiffness needs a clamped chain start")
        line = np.array([rho * Le for _, Le, rho, _ in elements])
        for e, (i, Le, rho, angle) in enumerate(elements):
            outboard = line[e] / 2 + line[e + 1:].sum() + nodal[i + 1:].sum()
            idx = np.arange(3 * i, 3 * i + 6)
            K[np.ix_(idx, idx)] += geometric_stiffness(Le, g * outboard * np.cos(angle), angle)
    clamped = (0, 1, 2) if clamp_start else ()
    return FrameFE(K, M, nodes, clamped, np.array(rows) if rows else None)


def _ea(EI: float, L: float, axial_factor):
    return None if axial_factor is None else axial_factor * EI / L**2


def arm_fe(theta, p: ArmParams, elements: int = 80,
           axial_factor=DEFAULT_AXIAL_FACTOR, gravity: bool = False) -> FrameFE:
    """FE model of the arm locked at ``theta = (theta1, theta2)`` rad, ``elements`` per link.

    ``gravity=False`` ignores ``p.g``; ``True`` adds the geometric stiffness of
    the static axial forces from ``p.g`` (module docstring).
    """
    th1, th2 = (float(t) for t in theta)
    links = [(p.L1, p.rho1, p.EI1, _ea(p.EI1, p.L1, axial_factor), th1, elements),
             (p.L2, p.rho2, p.EI2, _ea(p.EI2, p.L2, axial_factor), th1 + th2, elements)]
    bodies = {int(elements): (p.m_h, p.J_h), 2 * int(elements): (p.m_p, p.J_p)}
    return frame_chain(links, bodies, g=p.g if gravity else 0.0)


def cantilever_fe(L: float, rho: float, EI: float, elements: int = 80, tip_mass: float = 0.0,
                  tip_inertia: float = 0.0, angle: float = 0.0,
                  axial_factor=DEFAULT_AXIAL_FACTOR, g: float = 0.0) -> FrameFE:
    """A single clamped-free link (same element code), optionally with a tip body and gravity
    ``g`` along +X (``angle`` = 0: hanging, pi: standing)."""
    links = [(L, rho, EI, _ea(EI, L, axial_factor), angle, elements)]
    return frame_chain(links, {int(elements): (tip_mass, tip_inertia)}, g=g)


def fe_frequencies(theta, p: ArmParams, elements: int = 80, count: int | None = None,
                   axial_factor=DEFAULT_AXIAL_FACTOR, gravity: bool = False) -> np.ndarray:
    """Locked-joint FE natural frequencies of the arm at ``theta`` (rad), rad/s ascending.

    ``gravity`` selects the geometric stiffness of ``p.g`` (default off: g = 0).
    """
    return arm_fe(theta, p, elements, axial_factor, gravity).frequencies(count)
