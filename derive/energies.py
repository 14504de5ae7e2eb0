"""Kinetic and potential energy of the two-link elastic arm of MODEL.md (SymPy).

Everything is written in the links' own frames so the modal integrals of
:mod:`derive.modes` appear directly.  For a point at distance x on link i,
with deflection w_i(x) = phi_i(x) . q_i, the velocity expressed in link i's
undeformed frame (which turns at rate Omega_i) is

    v = (a - Omega_i w_i,  b + Omega_i x + dw_i/dt),

where (a, b) is the velocity of the link's joint in that frame: (0, 0) for
link 1 and the motor's velocity rotated by -gamma for link 2, with
gamma = theta2 + w1'(L1) the angle of link 2's frame relative to link 1's.
Integrating |v|^2 rho over the link gives the kinetic energy in terms of the
modal integrals, without expanding any integral symbolically.

``c`` below is either one :class:`~derive.modes.ModalConstants` (both links use
the same modes: the clamped-free basis) or a pair ``(c_link1, c_link2)`` (the
loaded basis: each link its own tip-loaded modes).  The modal Gram and
stiffness matrices enter as full matrices, so non-orthogonal bases work.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import PARAM_NAMES
from .modes import ModalConstants

__all__ = ["ArmSymbols", "arm_symbols", "kinetic_energy", "link_constants", "potential_energy",
           "tip_kinematics"]


@dataclass(frozen=True)
class ArmSymbols:
    """The SymPy symbols of the arm with n modes per link.

    ``z = (theta1, theta2, q11..q1n, q21..q2n)`` (MODEL.md order), ``zd`` its rates,
    ``params`` in :data:`derive.PARAM_NAMES` order.
    """

    n: int
    z: tuple
    zd: tuple
    params: tuple

    @property
    def k(self) -> int:
        return 2 + 2 * self.n

    def p(self, name: str) -> sp.Symbol:
        return self.params[PARAM_NAMES.index(name)]

    def link_q(self, i: int):
        """Modal coordinates of link i (1 or 2) as a column Matrix."""
        start = 2 + (i - 1) * self.n
        return sp.Matrix(self.z[start:start + self.n])

    def link_qd(self, i: int):
        start = 2 + (i - 1) * self.n
        return sp.Matrix(self.zd[start:start + self.n])


def arm_symbols(n: int) -> ArmSymbols:
    """Create the symbols for n modes per link (all real)."""
    qs = [f"q{i}{j}" for i in (1, 2) for j in range(1, n + 1)]
    z = sp.symbols(["theta1", "theta2", *qs], real=True)
    zd = sp.symbols(["theta1_d", "theta2_d", *[f"{q}_d" for q in qs]], real=True)
    params = sp.symbols(list(PARAM_NAMES), positive=True)
    return ArmSymbols(n=n, z=tuple(z), zd=tuple(zd), params=tuple(params))


def _vec(values) -> sp.Matrix:
    """High-precision constants as a SymPy column (30 significant digits)."""
    return sp.Matrix([sp.Float(v, 30) for v in values])


def _mat(rows) -> sp.Matrix:
    return sp.Matrix([[sp.Float(v, 30) if v != 0 else sp.Integer(0) for v in row] for row in rows])


def _quad(u: sp.Matrix, m: sp.Matrix, v: sp.Matrix):
    return (u.T * m * v)[0, 0]


def _dot(u: sp.Matrix, v: sp.Matrix):
    return (u.T * v)[0, 0]


def link_constants(c, i: int) -> ModalConstants:
    """The modal constants of link i (1 or 2): ``c`` itself, or ``c[i - 1]`` for a pair."""
    return c[i - 1] if isinstance(c, (tuple, list)) else c


class _Link:
    """Modal description of one link: its coordinates and scaled integrals."""

    def __init__(self, s: ArmSymbols, c: ModalConstants, i: int):
        c = link_constants(c, i)
        self.L, self.rho, self.EI = s.p(f"L{i}"), s.p(f"rho{i}"), s.p(f"EI{i}")
        self.q, self.qd = s.link_q(i), s.link_qd(i)
        self.mean, self.moment = _vec(c.mean), _vec(c.first_moment)
        self.gram, self.stiff = _mat(c.gram), _mat(c.stiffness)
        self.tip = _vec(c.tip_value)
        self.slope = _vec(c.tip_slope) / self.L
        self.mass = self.rho * self.L

    def tip_deflection(self, rates=False):
        return _dot(self.tip, self.qd if rates else self.q)

    def tip_angle(self, rates=False):
        return _dot(self.slope, self.qd if rates else self.q)

    def kinetic(self, a, b, omega):
        """int 1/2 rho |v|^2 dx for joint velocity (a, b) in the link frame, frame rate omega."""
        L, rho, q, qd = self.L, self.rho, self.q, self.qd
        t2 = (self.mass * (a**2 + b**2)
              - 2 * a * omega * self.mass * _dot(self.mean, q)
              + omega**2 * (self.mass * _quad(q, self.gram, q) + rho * L**3 / 3)
              + 2 * b * (omega * rho * L**2 / 2 + self.mass * _dot(self.mean, qd))
              + 2 * omega * rho * L**2 * _dot(self.moment, qd)
              + self.mass * _quad(qd, self.gram, qd))
        return t2 / 2

    def strain(self):
        return self.EI / self.L**3 * _quad(self.q, self.stiff, self.q) / 2


def tip_kinematics(s: ArmSymbols, c: ModalConstants) -> dict:
    """Frame angles, joint and tip positions (X down, Y horizontal) and their frame rates."""
    link1, link2 = _Link(s, c, 1), _Link(s, c, 2)
    th1, th2 = s.z[0], s.z[1]
    a1 = th1 + link1.tip_angle()                    # link 1's tip (motor) angle
    a2 = a1 + th2                                   # link 2's frame angle
    e1, e2 = link1.tip_deflection(), link2.tip_deflection()
    p1 = sp.Matrix([link1.L * sp.cos(th1) - e1 * sp.sin(th1),
                    link1.L * sp.sin(th1) + e1 * sp.cos(th1)])
    p2 = p1 + sp.Matrix([link2.L * sp.cos(a2) - e2 * sp.sin(a2),
                         link2.L * sp.sin(a2) + e2 * sp.cos(a2)])
    return {"link1": link1, "link2": link2, "a1": a1, "a2": a2,
            "payload_angle": a2 + link2.tip_angle(), "p1": p1, "p2": p2, "e1": e1, "e2": e2}


def kinetic_energy(s: ArmSymbols, c: ModalConstants):
    """K = 1/2 zd^T D(z) zd of links, hub J1, motor (m_h, J_h) and payload (m_p, J_p)."""
    kin = tip_kinematics(s, c)
    link1, link2 = kin["link1"], kin["link2"]
    th1d, th2d = s.zd[0], s.zd[1]
    m_h, J_h, J1, m_p, J_p = (s.p(x) for x in ("m_h", "J_h", "J1", "m_p", "J_p"))

    # Link 1 frame turns with theta1; its joint is fixed.
    k_link1 = link1.kinetic(0, 0, th1d)
    # Motor at link 1's tip: velocity in link 1's frame.
    e1, e1d = kin["e1"], link1.tip_deflection(rates=True)
    va, vb = -th1d * e1, th1d * link1.L + e1d
    omega_motor = th1d + link1.tip_angle(rates=True)
    k_motor = m_h * (va**2 + vb**2) / 2 + J_h * omega_motor**2 / 2
    # Link 2 frame: rotated by gamma = theta2 + w1'(L1) from link 1's frame.
    gamma = kin["a2"] - s.z[0]
    a = sp.cos(gamma) * va + sp.sin(gamma) * vb
    b = -sp.sin(gamma) * va + sp.cos(gamma) * vb
    omega2 = omega_motor + th2d
    k_link2 = link2.kinetic(a, b, omega2)
    # Payload at link 2's tip.
    e2, e2d = kin["e2"], link2.tip_deflection(rates=True)
    pa, pb = a - omega2 * e2, b + omega2 * link2.L + e2d
    k_payload = m_p * (pa**2 + pb**2) / 2 + J_p * (omega2 + link2.tip_angle(rates=True))**2 / 2
    return k_link1 + k_motor + k_link2 + k_payload + J1 * th1d**2 / 2


def potential_energy(s: ArmSymbols, c: ModalConstants):
    """V = gravity over every mass (g along +X) plus the links' strain energy."""
    kin = tip_kinematics(s, c)
    link1, link2 = kin["link1"], kin["link2"]
    th1, a2 = s.z[0], kin["a2"]
    g, m_h, m_p = s.p("g"), s.p("m_h"), s.p("m_p")
    x_tip1, x_tip2 = kin["p1"][0], kin["p2"][0]
    # int rho X dx over each link, X = x cos(angle) - w sin(angle) in the link's frame.
    x_link1 = (link1.rho * link1.L**2 / 2 * sp.cos(th1)
               - sp.sin(th1) * link1.mass * _dot(link1.mean, link1.q))
    x_link2 = (link2.mass * x_tip1 + link2.rho * link2.L**2 / 2 * sp.cos(a2)
               - sp.sin(a2) * link2.mass * _dot(link2.mean, link2.q))
    gravity = -g * (x_link1 + x_link2 + m_h * x_tip1 + m_p * x_tip2)
    return gravity + link1.strain() + link2.strain()
