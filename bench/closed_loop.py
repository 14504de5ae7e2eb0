"""Case 3B written the plain way (SciPy solve_ivp over SymPy-lambdified D, h, dV/dz), and
helpers that time flexarm's own closed loop.  Used by the closed-loop rows of ``run.py``.

The baseline is the same physics and control as ``flexarm_runtime.simulate``'s case 3B:
plant D zdd + h + dV/dz = B1 u; command generator (3.11) with poles -2, -2+-2j; inverse law
u = D2^-1 (-c2 - G2 e' - G1 e - G0 w + theta_c'' + v), (c2, D2) the theta rows of
D^-1 (-h - dV/dz) and D^-1 B1; servo state w' = theta - theta_c; stabiliser v = -F x_tilde
switched on (terminal solve_ivp event, then a second solve_ivp) where the state enters
|theta - theta*| <= 5 deg, |theta'| <= 3 deg/s.
"""
from __future__ import annotations


import numpy as np

THETA_STAR = np.radians([90.0, 60.0])
ALPHA, BETA = np.radians(5.0), np.radians(3.0)
METHOD = "DOP853"
RTOL, ATOL = 1e-8, 1e-10


class PlainLoop:
    """The 3B closed loop as a NumPy right-hand side; state (z, zd, c, w)."""

    def __init__(self, lam, k: int, p: np.ndarray, F: np.ndarray, q_star: np.ndarray,
                 command_poles=(-2.0, -2 + 2j, -2 - 2j), gains=(2000.0, 400.0, 30.0)):
        self.lam, self.k, self.p = lam, k, p
        self.F, self.q_star = F, q_star
        _, self.a2, self.a1, self.a0 = np.poly(command_poles).real
        self.G0, self.G1, self.G2 = gains
        self.nx = 2 * k + 8
        self.B1 = np.zeros((k, 2))
        self.B1[:2, :2] = np.eye(2)
        self.nfev = 0

    def terms(self, z, zd):
        D, h, gV = self.lam(z, zd, self.p)
        D = np.asarray(D, dtype=float)
        h = np.asarray(h, dtype=float).ravel()
        gV = np.asarray(gV, dtype=float).ravel()
        return D, h, gV

    def control(self, x, s):
        k = self.k
        z, zd, c, w = x[:k], x[k:2 * k], x[2 * k:2 * k + 6], x[2 * k + 6:]
        th_c, th_c_d, th_c_dd = c[0:2], c[2:4], c[4:6]
        D, h, gV = self.terms(z, zd)
        sol = np.linalg.solve(D, np.column_stack([-h - gV, self.B1]))
        c2, D2 = sol[:2, 0], sol[:2, 1:3]
        e, e_d = z[:2] - th_c, zd[:2] - th_c_d
        rhs = -c2 - self.G2 * e_d - self.G1 * e - self.G0 * w + th_c_dd
        if s:
            x_tilde = np.concatenate([e, z[2:] - self.q_star, e_d, zd[2:], w])
            rhs = rhs - self.F @ x_tilde
        return np.linalg.solve(D2, rhs), D, h, gV

    def rhs(self, s):
        k = self.k

        def f(t, x):
            self.nfev += 1
            z, zd, c, w = x[:k], x[k:2 * k], x[2 * k:2 * k + 6], x[2 * k + 6:]
            u, D, h, gV = self.control(x, s)
            zdd = np.linalg.solve(D, self.B1 @ u - h - gV)
            th, thd, thdd = c[0:2], c[2:4], c[4:6]
            cd = np.concatenate([thd, thdd, -self.a2 * thdd - self.a1 * thd
                                 - self.a0 * (th - THETA_STAR)])
            return np.concatenate([zd, zdd, cd, z[:2] - th])
        return f

    def switch_event(self):
        k = self.k

        def g(t, x):
            z, zd = x[:k], x[k:2 * k]
            return max(np.max(np.abs(z[:2] - THETA_STAR) / ALPHA - 1),
                       np.max(np.abs(zd[:2]) / BETA - 1))
        g.terminal = True
        g.direction = -1
        return g

    def run(self, t_end: float, method: str = METHOD):
        """Integrate from rest to t_end; returns (x(t_end), t_switch or None, info dict)."""
        from scipy.integrate import solve_ivp
        self.nfev = 0
        x0 = np.zeros(self.nx)
        r1 = solve_ivp(self.rhs(False), (0.0, t_end), x0, method=method, rtol=RTOL, atol=ATOL,
                       events=self.switch_event())
        if r1.status == 1:                       # switched: stabiliser on until t_end
            t_sw = float(r1.t_events[0][0])
            x_sw = r1.y_events[0][0]
            r2 = solve_ivp(self.rhs(True), (t_sw, t_end), x_sw, method=method, rtol=RTOL,
                           atol=ATOL)
            if r2.status != 0:
                raise RuntimeError(f"baseline second phase failed: {r2.message}")
            return r2.y[:, -1], t_sw, {"nfev": self.nfev, "steps": r1.t.size + r2.t.size}
        if r1.status != 0:
            raise RuntimeError(f"baseline failed: {r1.message}")
        return r1.y[:, -1], None, {"nfev": self.nfev, "steps": r1.t.size}


def plain_loop(lam, model):
    """The baseline loop for the nominal arm of case 3B with flexarm's stabiliser gain F."""
    from flexarm_runtime.params import ArmParams
    from flexarm_runtime.simulate import _inverse_design
    P = ArmParams.nominal()
    d = _inverse_design(model, P, 2.0, None)
    return PlainLoop(lam, model.k, P.as_vector(), np.asarray(d.F), np.asarray(d.z_star[2:]))


def ours_integration_only(model, case_id="3B", t_end=None):
    """Return a callable running only the run_continuous calls of simulate(case) (warm)."""
    from flexarm_runtime.cases import get_case
    from flexarm_runtime.command import tracking_gains
    from flexarm_runtime.integrate import run_continuous
    from flexarm_runtime.loops import inverse_loop
    from flexarm_runtime.params import ArmParams
    from flexarm_runtime.simulate import GRID, THETA_STAR as TS, TRACKING_POLES, _inverse_design
    case = get_case(case_id)
    t_end = case.t_end if t_end is None else t_end
    design = ArmParams.nominal()
    plant = design.replace(**case.plant)
    d = _inverse_design(model, design, case.elastic_shift, case.elastic_poles)
    spec = inverse_loop(model, tuple(case.command_poles), case.controller == "simplified")
    G0, G1, G2 = tracking_gains(TRACKING_POLES)
    P = spec.params.pack(p_plant=plant.as_vector(), p_inv=plant.as_vector(), theta_star=TS,
                         G0=G0, G1=G1, G2=G2, F=d.F, q_star=d.z_star[2:], s=0.0)
    P_on = P.copy()
    P_on[spec.params.slices["s"]] = 1.0
    x0 = np.zeros(spec.state.size)

    def run():
        seg = run_continuous(spec.loop, x0, P, 0.0, t_end, GRID, use_event=True)
        if seg.stop != "event":
            return seg.x_stop, None
        seg2 = run_continuous(spec.loop, seg.x_stop, P_on, seg.t_stop, t_end, GRID,
                              use_event=False)
        return seg2.x_stop, seg.t_stop
    return run
