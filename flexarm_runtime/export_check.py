"""Run an exported controller from Python: load its C through ctypes, close the loop on the plant.

Used by ``tests/test_export.py`` and ``bench/export_rows.py``:

* :class:`CController` -- the compiled ``flexarm_ctrl.c`` (a shared library) with the
  same ``step(x, t) -> (code, u)`` as :class:`~.export_design.ReferenceController`;
* :func:`plant_step` -- the case's arm over one sample with the torque held (RK4
  substeps of at most :data:`.sampled.MAX_SUBSTEP`, compiled by :func:`.jit.native`);
* :func:`lockstep` -- the sampled closed loop: the Python reference drives the plant,
  the C controller reads the same states, both torques are recorded;
* :func:`c_closed_loop` -- the C controller alone driving the plant (fast; for rate studies).
"""
from __future__ import annotations

import ctypes
import math
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from .export_c import compile_c, ctypes_structs
from .export_design import ExportSpec, ReferenceController
from .jit import native
from .model import load_model
from .params import ArmParams
from .sampled import MAX_SUBSTEP

__all__ = ["CController", "build_shared", "plant_step", "lockstep", "c_closed_loop"]


def build_shared(src_dir, out=None, flags=("-std=c99", "-O2")) -> Path:
    """Compile ``src_dir/flexarm_ctrl.c`` to a shared library (``-fPIC -shared``)."""
    src_dir = Path(src_dir)
    out = Path(out or src_dir / "libflexarm_ctrl.so")
    compile_c([src_dir / "flexarm_ctrl.c"], out, flags=flags, extra=("-fPIC", "-shared"))
    return out


class CController:
    """The compiled controller; ``params`` (by field name) override the default initialiser."""

    def __init__(self, spec: ExportSpec, library, params: dict | None = None):
        self.spec = spec
        self.lib = ctypes.CDLL(str(library))
        Params, State = ctypes_structs(spec)
        default = Params.in_dll(self.lib, "flexarm_ctrl_default_params")
        self.params = Params()
        ctypes.memmove(ctypes.byref(self.params), ctypes.byref(default), ctypes.sizeof(Params))
        for name, value in (params or {}).items():
            self.set_param(name, value)
        self.state = State()
        self.lib.flexarm_ctrl_init(ctypes.byref(self.state), ctypes.byref(self.params))
        self._step = self.lib.flexarm_ctrl_step
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double,
                               ctypes.c_void_p, ctypes.c_void_p]
        self._x = np.zeros(spec.nx)
        self._u = np.zeros(2)

    def set_param(self, name: str, value) -> None:
        cur = getattr(self.params, name)
        if isinstance(cur, (int, float)):
            setattr(self.params, name, type(cur)(value))
            return
        flat = np.asarray(value, float).ravel()
        if isinstance(cur[0], (int, float)):
            for i, v in enumerate(flat):
                cur[i] = v
        else:
            cols = len(cur[0])
            for i, v in enumerate(flat):
                cur[i // cols][i % cols] = v

    def param(self, name: str) -> np.ndarray:
        """A parameter's value as read back from the C struct."""
        cur = getattr(self.params, name)
        if isinstance(cur, (int, float)):
            return np.asarray(cur)
        return np.array([list(r) if not isinstance(r, (int, float)) else r for r in cur], float)

    def step(self, x, t: float):
        """(code, u (2,)) -- ``flexarm_ctrl_step`` at state x (nx,) and time t."""
        self._x[:] = x
        code = self._step(ctypes.byref(self.state), self._x.ctypes.data, float(t),
                          ctypes.byref(self.params), self._u.ctypes.data)
        return code, self._u.copy()


@lru_cache(maxsize=None)
def _plant_function(n: int, dt: float):
    model = load_model(n)
    k = model.k
    fd = model.casadi_function("forward_dynamics")
    y, u, p = ca.SX.sym("y", 2 * k), ca.SX.sym("u", 2), ca.SX.sym("p", 12)

    def f(y):
        return ca.vertcat(y[k:], fd(y[:k], y[k:], u, p))

    n_sub = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
    h = dt / n_sub
    k1 = f(y)
    k2 = f(y + h / 2 * k1)
    k3 = f(y + h / 2 * k2)
    k4 = f(y + h * k3)
    sub = ca.Function("rk4", [y, u, p], [y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    ym, um, pm = ca.MX.sym("y", 2 * k), ca.MX.sym("u", 2), ca.MX.sym("p", 12)
    yn = ym
    for _ in range(n_sub):            # MX calls: the substep's C is generated once
        yn = sub(yn, um, pm)
    return native(ca.Function(f"export_plant_n{n}_{n_sub}", [ym, um, pm], [yn]))


def plant_step(n: int, dt: float):
    """``step(x, u, p) -> x`` of the arm over dt with u held (compiled; cached per (n, dt))."""
    fun = _plant_function(n, float(dt))
    return lambda x, u, p: fun(x, u, p)[0].ravel()


def lockstep(spec: ExportSpec, c_ctrl: CController, ref: ReferenceController, dt: float,
             t_end: float, plant: ArmParams | None = None):
    """Closed loop sampled every dt: the reference's torque drives the plant, C reads the same x.

    Returns ``(t (N,), X (N, nx), u_ref (N, 2), u_c (N, 2), codes (N, 2), switched (N, 2))``,
    the last two for (reference, C).  Stops early at a state beyond 20 rad or 100 rad/s.
    """
    plant = plant or ArmParams.nominal().replace(**spec.case.plant)
    p = plant.as_vector()
    step = plant_step(spec.n, dt)
    x = np.zeros(spec.nx)
    rows = []
    n_steps = int(round(t_end / dt))
    for i in range(n_steps + 1):
        t = i * dt
        code_r, u_r = ref.step(x, t)
        code_c, u_c = c_ctrl.step(x, t)
        rows.append((t, x.copy(), u_r, u_c, (code_r, code_c),
                     (ref.mem["switched"], c_ctrl.state.switched)))
        if code_r < 0 or np.abs(x[:2]).max() > 20 or np.abs(x[spec.k:spec.k + 2]).max() > 100:
            break
        x = step(x, u_r, p)
    cols = list(zip(*rows))
    return (np.array(cols[0]), np.array(cols[1]), np.array(cols[2]), np.array(cols[3]),
            np.array(cols[4]), np.array(cols[5]))


def c_closed_loop(spec: ExportSpec, library, rate: float, t_end: float) -> dict:
    """The C controller driving the case's arm with a zero-order hold at ``rate`` Hz.

    Returns the switching time (None if never), peak |u| per joint, and the final
    theta (deg), theta' (deg/s); stops early on a refused step or |theta| > 20 rad.
    """
    c = CController(spec, library)
    step = plant_step(spec.n, 1.0 / rate)
    p = ArmParams.nominal().replace(**spec.case.plant).as_vector()
    x, u_max, t_switch, t = np.zeros(spec.nx), np.zeros(2), None, 0.0
    for i in range(int(round(t_end * rate)) + 1):
        t = i / rate
        code, u = c.step(x, t)
        u_max = np.maximum(u_max, np.abs(u))
        if c.state.switched and t_switch is None:
            t_switch = t
        if code < 0 or np.abs(x[:2]).max() > 20:
            break
        x = step(x, u, p)
    return {"rate_hz": rate, "t_end": t, "t_switch": t_switch, "u_max": u_max.tolist(),
            "theta_deg": np.degrees(x[:2]).tolist(),
            "theta_d_deg_s": np.degrees(x[spec.k:spec.k + 2]).tolist()}
