"""How the controller meets the arm: sample rate, actuators, delay, sensors and observer.

A :class:`Hardware` given to :func:`~flexarm_runtime.simulate.simulate` runs the
case's controller as a digital controller (:mod:`.digital`): it samples at
``sample_rate``, holds its torque (zero-order hold), its command reaches the
motors ``delay`` seconds later, each motor saturates at ``torque_limit`` and
follows the command with a first-order lag of time constant ``motor_lag``.
With an ``observer`` the controller reads only the sensors (:mod:`.sensors`)
and feeds its laws with the estimate; without one it reads the exact state.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .observer import OBSERVERS
from .sensors import Sensors

__all__ = ["Hardware", "MAX_DELAY_SAMPLES", "DEFAULT_CONTROL_RATE", "record_interval"]

#: Longest delay, in sample periods, the delay line holds.
MAX_DELAY_SAMPLES = 64
#: Default rate of a digital controller, Hz: the held inverse law needs >= 50 kHz on this arm
#: (docs/REPORT.md); chapter 5's adaptive law needs ~1 MHz (simulate.DEFAULT_SAMPLE_RATE).
DEFAULT_CONTROL_RATE = 100_000.0
#: Trajectories are recorded on this grid (s) when the sample period is shorter.
RECORD_GRID = 1e-3


def record_interval(sample_period: float) -> tuple[float, int]:
    """(record interval s, samples per record): the 1 ms grid, or every sample if T > 1 ms."""
    if sample_period > RECORD_GRID * (1 + 1e-12):
        return sample_period, 1
    per = int(round(RECORD_GRID / sample_period))
    if abs(per * sample_period - RECORD_GRID) > 1e-9 * RECORD_GRID:
        raise ValueError(f"sample rate {1 / sample_period:g} Hz must be a whole multiple of "
                         f"1000 Hz, or at most 1000 Hz")
    return RECORD_GRID, per


@dataclass(frozen=True)
class Hardware:
    """A digital controller on real actuators.

    Parameters
    ----------
    sample_rate : float
        Controller rate, Hz (zero-order hold); above 1 kHz a whole multiple of 1 kHz.
    torque_limit : (float, float) or None
        Saturation of joint 1 and joint 2 torques, N m (None: unlimited).
    motor_lag : float
        Time constant tau of each motor's first-order lag, s (0: none).
    delay : float
        Pure delay between the controller's output and the motors, s; any value
        up to ``MAX_DELAY_SAMPLES`` periods (a fractional part is applied exactly).
    observer : {None, "luenberger", "kalman"}
        Read only the sensors and estimate q, q' (None: the exact state).
    sensors : Sensors
        Noise and quantisation of the measurements (used with an observer).
    observer_poles : tuple of complex, optional
        Luenberger: continuous-time error poles (2k), default
        :func:`~flexarm_runtime.observer.default_observer_poles`.
    observer_start_deg : float
        The estimate starts once both joints are this close to theta*, deg (default
        360: from t = 0; the default poles keep the z*-designed gain stable along the motion).
    observer_scope : {"all", "stabiliser"}
        Which laws read the estimate: all of them and the switch (measured variables
        only), or only the stabiliser (the tracking law reads the exact state).
    """

    sample_rate: float = DEFAULT_CONTROL_RATE
    torque_limit: tuple | None = None
    motor_lag: float = 0.0
    delay: float = 0.0
    observer: str | None = None
    sensors: Sensors = field(default_factory=Sensors)
    observer_poles: tuple | None = None
    observer_start_deg: float = 360.0
    observer_scope: str = "all"

    def __post_init__(self):
        if not (np.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ValueError(f"sample_rate must be a positive frequency in Hz, got {self.sample_rate!r}")
        record_interval(self.sample_period)
        if self.torque_limit is not None:
            lim = tuple(float(v) for v in self.torque_limit)
            if len(lim) != 2 or not all(np.isfinite(v) and v > 0 for v in lim):
                raise ValueError(f"torque_limit must be two positive torques in N m, got {self.torque_limit!r}")
            object.__setattr__(self, "torque_limit", lim)
        if not (np.isfinite(self.motor_lag) and self.motor_lag >= 0):
            raise ValueError(f"motor_lag must be a time constant >= 0 s, got {self.motor_lag!r}")
        if not (np.isfinite(self.delay) and 0 <= self.delay <= MAX_DELAY_SAMPLES * self.sample_period):
            raise ValueError(f"delay must be between 0 and {MAX_DELAY_SAMPLES} sample periods "
                             f"({MAX_DELAY_SAMPLES * self.sample_period:g} s at {self.sample_rate:g} Hz), "
                             f"got {self.delay!r}")
        if self.observer is not None and self.observer not in OBSERVERS:
            raise ValueError(f"observer must be one of {OBSERVERS} or None, got {self.observer!r}")
        if self.observer_scope not in ("all", "stabiliser"):
            raise ValueError(f"observer_scope must be 'all' or 'stabiliser', got {self.observer_scope!r}")
        if self.observer is None and not self.sensors.ideal:
            raise ValueError("sensor noise and quantisation need an observer: without one the "
                             "controller reads the exact state")

    @property
    def sample_period(self) -> float:
        return 1.0 / self.sample_rate

    @property
    def delay_split(self) -> tuple[int, float]:
        """(whole sample periods m, fraction f in [0, 1)) of the delay."""
        r = self.delay / self.sample_period
        m = int(np.floor(r + 1e-9))
        f = r - m
        return m, (0.0 if f < 1e-9 else float(f))

    def summary(self) -> dict:
        """The non-default settings, for a run's JSON."""
        out = {"control_rate_hz": self.sample_rate}
        if self.torque_limit is not None:
            out["torque_limit"] = list(self.torque_limit)
        for name in ("motor_lag", "delay"):
            if getattr(self, name):
                out[name] = getattr(self, name)
        if self.observer is not None:
            out["observer"] = self.observer
            out["observer_scope"] = self.observer_scope
            s = self.sensors
            out["sensors"] = {k: getattr(s, k) for k in ("noise_theta", "noise_strain",
                                                        "quant_theta", "quant_strain", "seed")}
        return out
