"""Run a thesis case by id: design the stabiliser once, integrate the phases, measure the figures.

Chapters 3-4: the inverse (or simplified) law tracks the command; the
stabiliser closes at the first instant the state enters N_s (3.25), located
by bisection, and stays closed.  Chapter 5: the sampled adaptive law acts
until ``switch_time``; then it is off and u = u* - F dx (5.23) acts alone.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .cases import Case, get_case
from .command import ReferenceModel, tracking_gains
from .controllers import AdaptiveDesign
from .digital import digital_loop, initial_state, pack_params, run_digital
from .hardware import Hardware
from .integrate import run_continuous
from .loops import inverse_loop, plant_stabiliser_loop
from .metrics import Trajectory, compute_metrics
from .model import Model, load_model
from .observer import ObserverDesign, design_observer
from .params import ArmParams
from .sampled import adaptive_loop, run_adaptive
from .stabilizer import StabiliserDesign, design_inverse_stabiliser, design_plant_stabiliser

__all__ = ["SimulationResult", "simulate", "THETA_STAR", "TRACKING_POLES",
           "DEFAULT_SAMPLE_RATE", "INVERSION_MODELS"]

THETA_STAR = np.radians([90.0, 60.0])
TRACKING_POLES = (-10.0, -10 + 10j, -10 - 10j)
#: Sample rate of the adaptive controller, Hz (see docs: the law diverges at 100 kHz here).
DEFAULT_SAMPLE_RATE = 1_000_000.0
INVERSION_MODELS = ("plant", "nominal")
GRID = 1e-3


@dataclass
class SimulationResult:
    """A finished run: its case, settings, design, samples and figures."""

    case: Case
    n: int
    plant: ArmParams
    design_params: ArmParams
    inversion_model: str
    stabiliser: StabiliserDesign | None
    trajectory: Trajectory
    metrics: dict
    wall_s: float
    sample_rate: float | None = None
    complete: "SimulationResult | None" = None
    hardware: Hardware | None = None
    observer: ObserverDesign | None = None
    #: (N, 4) theta_hat - theta (rad) and tip_hat - tip (m) on the trajectory's grid.
    estimation_error: np.ndarray | None = None
    basis: str = "clamped-free"

    def summary(self) -> dict:
        """The INTERFACE.md JSON object of this run."""
        out = {"case": self.case.id, "n": self.n, **self.metrics, "wall_s": round(self.wall_s, 3)}
        if self.case.controller != "inverse":
            out["controller"] = self.case.controller
        if self.inversion_model != "plant":
            out["inversion_model"] = self.inversion_model
        if self.basis != "clamped-free":
            out["basis"] = self.basis
        if self.sample_rate is not None:
            out["sample_rate_hz"] = self.sample_rate
        if self.stabiliser is not None and self.stabiliser.method != "place":
            out["stabiliser_method"] = self.stabiliser.method
        if self.hardware is not None:
            out["hardware"] = self.hardware.summary()
        if self.estimation_error is not None and len(self.estimation_error):
            e = np.abs(self.estimation_error)
            after = self.trajectory.stabiliser
            out["estimation"] = {
                "theta_err_max_deg": [round(float(v), 6) for v in np.degrees(e[:, :2].max(0))],
                "tip_err_max_cm": [round(float(v), 6) for v in 100 * e[:, 2:].max(0)],
                "tip_err_rms_stabilised_cm": ([round(float(v), 6) for v in 100 * np.sqrt(
                    np.mean(self.estimation_error[after, 2:] ** 2, axis=0))] if after.any() else None)}
        if self.complete is not None:
            out["complete"] = {k: v for k, v in self.complete.summary().items()
                               if k not in ("case", "n")}
        return out


@lru_cache(maxsize=64)
def _inverse_design(model: Model, design: ArmParams, shift: float, elastic_poles):
    return design_inverse_stabiliser(model, design, THETA_STAR, tracking_gains(TRACKING_POLES),
                                     shift=shift, elastic_poles=elastic_poles,
                                     tracking_poles=TRACKING_POLES)


@lru_cache(maxsize=64)
def _plant_design(model: Model, design: ArmParams, shift_rigid: float, shift_elastic: float,
                  method: str):
    return design_plant_stabiliser(model, design, THETA_STAR, shift_rigid=shift_rigid,
                                   shift_elastic=shift_elastic, method=method)


def _segment_traj(spec, seg, P, stab: bool, t_extra=None, x_extra=None) -> Trajectory:
    t, X = seg.t, seg.X
    if x_extra is not None:
        t, X = np.append(t, t_extra), np.vstack([X, x_extra[None]])
    out = spec.loop.evaluate_outputs(X.T, P)
    k = spec.state.slices["z"].stop
    return Trajectory(t=t, z=X[:, :k], zd=X[:, k:2 * k], theta_c=out["theta_c"],
                      theta_c_d=out["theta_c_d"], u=out["u"], tip=out["tip"],
                      stabiliser=np.full(len(t), stab))


def _run_inverse(model, case, plant, design, p_inv, t_end):
    d = _inverse_design(model, design, case.elastic_shift, case.elastic_poles)
    spec = inverse_loop(model, tuple(case.command_poles), case.controller == "simplified",
                        p_inv is plant)
    G0, G1, G2 = tracking_gains(TRACKING_POLES)
    P = spec.params.pack(p_plant=plant.as_vector(), p_inv=p_inv.as_vector(),
                         theta_star=THETA_STAR, G0=G0, G1=G1, G2=G2, F=d.F,
                         q_star=d.z_star[2:], s=0.0)
    x0 = np.zeros(spec.state.size)
    switched = case.stabiliser == "switched"
    seg = run_continuous(spec.loop, x0, P, 0.0, t_end, GRID, use_event=switched)
    if seg.stop != "event":
        traj = _segment_traj(spec, seg, P, False)
        traj.outcome = "ok" if seg.stop == "end" else "unbounded"
        traj.t_unbounded = seg.t_stop if seg.stop == "unbounded" else None
        return traj, d
    first = _segment_traj(spec, seg, P, False, seg.t_stop, seg.x_stop)
    P_on = P.copy()
    P_on[spec.params.slices["s"]] = 1.0
    seg2 = run_continuous(spec.loop, seg.x_stop, P_on, seg.t_stop, t_end, GRID, use_event=False)
    second = _segment_traj(spec, seg2, P_on, True)
    traj = Trajectory.concatenate([first, second], t_switch=seg.t_stop,
                                  outcome="ok" if seg2.stop == "end" else "unbounded",
                                  t_unbounded=seg2.t_stop if seg2.stop == "unbounded" else None)
    return traj, d


#: A design whose closed loop has a real part beyond this (1/s) is integrated as stiff.
STIFF_RATE = 1e3


def _is_stiff(design: StabiliserDesign) -> bool:
    """A closed-loop pole far left of the elastic modes' resolution makes the loop stiff."""
    return bool(np.max(-design.closed_loop_poles.real) > STIFF_RATE)


@lru_cache(maxsize=16)
def _adaptive_phase(model: Model, plant: ArmParams, sample_rate: float, t_switch: float):
    """The sampled adaptive phase up to the switch: (Trajectory, stop, t_stop, state at the end).

    It does not depend on the stabiliser, so runs differing only in the stabiliser share it.
    """
    k = model.k
    ref = ReferenceModel()
    ad = AdaptiveDesign()
    loop = adaptive_loop(model, ref, ad, 1.0 / sample_rate)
    S = loop.state
    x0 = S.pack(z=np.zeros(k), zd=np.zeros(k), c=np.zeros(ref.size), beta=ad.beta0,
                eps=ad.eps0, u_max=np.zeros(2), thd_max=np.zeros(2), tip_max=np.zeros(2),
                err_max=np.zeros(2))
    Pa = loop.params.pack(p_plant=plant.as_vector(), theta_star=THETA_STAR)
    t, X, stop, t_stop = run_adaptive(loop, x0, Pa, t_switch)
    rec = loop.record.map(len(t))(X.T, np.repeat(Pa[:, None], len(t), axis=1))
    last = X[-1]
    peaks = {"u_m": S.unpack(last, "u_max"), "thd_m": S.unpack(last, "thd_max"),
             "ue_m": S.unpack(last, "tip_max"), "the_m": S.unpack(last, "err_max")}
    traj = Trajectory(t=t, z=X[:, :k], zd=X[:, k:2 * k], theta_c=np.array(rec[1]).T,
                      theta_c_d=np.array(rec[2]).T, u=np.array(rec[0]).T,
                      tip=np.array(rec[3]).T, stabiliser=np.zeros(len(t), bool), peaks=peaks)
    x_end = np.concatenate([S.unpack(last, "z"), S.unpack(last, "zd"), S.unpack(last, "c")])
    return traj, stop, t_stop, x_end


def _run_chapter5(model, case, plant, design, t_end, sample_rate, stabiliser_opts):
    d = _plant_design(model, design, *stabiliser_opts)
    ref = ReferenceModel()
    spec = plant_stabiliser_loop(model, ref)
    k = model.k
    parts = []
    t_switch = case.switch_time or 0.0
    x_ph = np.zeros(2 * k + ref.size)
    if case.controller == "adaptive" and t_switch > 0:
        # a run shorter than the adaptive phase ends in it, without a switch
        t_adapt = min(t_switch, t_end)
        traj, stop, t_stop, x_ph = _adaptive_phase(model, plant, float(sample_rate), t_adapt)
        parts.append(traj)
        if stop == "unbounded":
            return Trajectory.concatenate(parts, outcome="unbounded", t_unbounded=t_stop), d
        if t_end <= t_switch:
            return Trajectory.concatenate(parts, outcome="ok"), d
    P = spec.params.pack(p_plant=plant.as_vector(), theta_star=THETA_STAR, F=d.F,
                         q_star=d.z_star[2:], u_star=d.u_star)
    x0 = np.concatenate([x_ph, np.zeros(2)])
    seg = run_continuous(spec.loop, x0, P, t_switch, t_end, GRID, use_event=False,
                         stiff=_is_stiff(d))
    parts.append(_segment_traj(spec, seg, P, True))
    return Trajectory.concatenate(parts, t_switch=t_switch,
                                  outcome="ok" if seg.stop == "end" else "unbounded",
                                  t_unbounded=seg.t_stop if seg.stop == "unbounded" else None), d


@lru_cache(maxsize=32)
def _observer(model: Model, design: ArmParams, z_star_key: tuple, hardware: Hardware) -> ObserverDesign:
    return design_observer(hardware.observer, model, design, np.array(z_star_key),
                           hardware.sample_period, hardware.sensors, poles=hardware.observer_poles)


def _run_digital(model, case, plant, design, p_inv, hardware: Hardware, t_end, stabiliser_opts):
    """The case's controller as a digital controller (:mod:`.digital`): (traj, design, observer, est)."""
    k, T = model.k, hardware.sample_period
    _, frac = hardware.delay_split
    structure = dict(observer=hardware.observer is not None, split_delay=frac > 0,
                     ekf=hardware.observer == "ekf")
    if case.chapter in (3, 4):
        d = _inverse_design(model, design, case.elastic_shift, case.elastic_poles)
        loop = digital_loop(model, "inverse", T, command_poles=tuple(case.command_poles),
                            simplified=case.controller == "simplified", **structure)
        extra = dict(gains=tracking_gains(TRACKING_POLES), may_switch=case.stabiliser == "switched")
    else:
        d = _plant_design(model, design, *stabiliser_opts)
        loop = digital_loop(model, "chapter5", T, **structure)
        t_sw = (case.switch_time or 0.0) if case.controller == "adaptive" else 0.0
        extra = dict(k_switch=int(round(t_sw / T)))
    obs = _observer(model, design, tuple(d.z_star), hardware) if hardware.observer else None
    # the estimate starts from the static deflection where it starts: the hanging arm
    # (theta = 0, gravity along the links) at t = 0, else the terminal q*
    q_init = (model.equilibrium(np.zeros(2), p_inv)[0][2:] if hardware.observer_start_deg >= 180
              else d.z_star[2:])
    P = pack_params(loop, plant=plant, p_inv=p_inv, theta_star=THETA_STAR, stabiliser=d,
                    hardware=hardware, observer=obs, q_init=q_init, **extra)
    run = run_digital(loop, initial_state(loop, k), P, t_end, hardware.sensors.seed,
                      noisy=not hardware.sensors.ideal)
    u, th_c, th_c_d, tip, _, est = (np.array(v).T for v in loop.record.map(len(run.t))(
        run.X.T, np.repeat(P[:, None], len(run.t), axis=1)))
    S, last = loop.state, run.X[-1]
    if case.chapter in (3, 4):
        on = S.unpack(run.X, "s")[:, 0] > 0.5
        t_switch = float(S.unpack(last, "t_sw")[0]) if on.any() else None
    else:
        on = run.t >= extra["k_switch"] * T - 1e-12
        t_switch = extra["k_switch"] * T if on.any() else None     # not reached: no switch
    peaks = {"u_m": S.unpack(last, "u_max"), "thd_m": S.unpack(last, "thd_max"),
             "ue_m": S.unpack(last, "tip_max"), "the_m": S.unpack(last, "err_max")}
    ok = run.outcome == "end"
    traj = Trajectory(t=run.t, z=run.X[:, :k], zd=run.X[:, k:2 * k], theta_c=th_c, theta_c_d=th_c_d,
                      u=u, tip=tip, stabiliser=on, outcome="ok" if ok else "unbounded",
                      t_unbounded=None if ok else run.t_stop, t_switch=t_switch, peaks=peaks)
    return traj, d, obs, (est if obs is not None else None)


def simulate(case: Case | str, n: int = 2, plant: ArmParams | None = None,
             design_params: ArmParams | None = None, inversion_model: str = "plant",
             t_end: float | None = None, sample_rate: float = DEFAULT_SAMPLE_RATE,
             stabiliser_opts: tuple = (2.0, 2.0, "place"), compare: bool = True,
             hardware: Hardware | None = None,
             basis: str = "clamped-free") -> SimulationResult:
    """Simulate a case of the thesis.

    Parameters
    ----------
    case : Case or str
        Case or its id ("3B", ...).
    plant : ArmParams, optional
        The simulated arm; default the design arm with the case's payload.
    design_params : ArmParams, optional
        The arm the stabiliser is designed for; default :meth:`ArmParams.nominal`.
    inversion_model : {"plant", "nominal"}
        Which arm the inversion (c2, D2) evaluates (MODEL.md).
    t_end : float, optional
        Simulated time (s), default the case's.
    sample_rate : float
        Adaptive controller's zero-order-hold rate, Hz (chapter 5).
    stabiliser_opts : (shift_rigid, shift_elastic, method)
        Chapter 5 stabiliser design.
    compare : bool
        Also run the case's comparison controller, if it names one.
    basis : {"clamped-free", "loaded"}
        Mode-shape basis of the model (``load_model(n, basis=...)``); plant,
        inversion and stabiliser all use it.
    hardware : Hardware, optional
        Run the controller as a digital controller on real actuators, optionally
        from the sensors through an observer (:mod:`.hardware`); ``sample_rate``
        is then ignored (the hardware's rate applies to every law).
    """
    case = get_case(case) if isinstance(case, str) else case
    if inversion_model not in INVERSION_MODELS:
        raise ValueError(f"inversion_model must be one of {INVERSION_MODELS}, got {inversion_model!r}")
    t_end = case.t_end if t_end is None else float(t_end)
    if not np.isfinite(t_end) or t_end <= 0:
        raise ValueError(f"t_end must be a positive number of seconds, got {t_end}")
    if not np.isfinite(sample_rate) or sample_rate <= 0:
        raise ValueError(f"sample_rate must be a positive frequency in Hz, got {sample_rate}")
    design = design_params or ArmParams.nominal()
    plant = plant or design.replace(**case.plant)
    model = load_model(n, basis=basis)
    t0 = time.perf_counter()
    obs = est = None
    p_inv = plant if inversion_model == "plant" else design
    if hardware is not None:
        traj, d, obs, est = _run_digital(model, case, plant, design, p_inv, hardware, t_end,
                                         stabiliser_opts)
        rate = None
    elif case.chapter in (3, 4):
        traj, d = _run_inverse(model, case, plant, design, p_inv, t_end)
        rate = None
    else:
        traj, d = _run_chapter5(model, case, plant, design, t_end, sample_rate, stabiliser_opts)
        rate = sample_rate if case.controller == "adaptive" else None
    z_plant, _ = model.equilibrium(THETA_STAR, plant)
    metrics = compute_metrics(traj, THETA_STAR, model.tip_deflection(z_plant, plant))
    result = SimulationResult(case=case, n=n, plant=plant, design_params=design,
                              inversion_model=inversion_model, stabiliser=d, trajectory=traj,
                              metrics=metrics, wall_s=time.perf_counter() - t0, sample_rate=rate,
                              hardware=hardware, observer=obs, estimation_error=est,
                              basis=basis)
    if compare and case.compare_with:
        result.complete = simulate(case.with_controller(case.compare_with), n, plant, design,
                                   inversion_model, t_end, sample_rate, stabiliser_opts, False,
                                   hardware, basis)
    return result
