"""Command-line options for a digital controller on real hardware (:class:`.Hardware`)."""
from __future__ import annotations

from .cli_args import UsageError

__all__ = ["add_hardware_options", "hardware_from_args"]

_SENSOR_OPTIONS = ("noise_theta", "noise_strain", "quant_theta", "quant_strain")


def add_hardware_options(p) -> None:
    """--digital, --control-rate, --torque-limit, --motor-lag, --delay, --observer and the sensors."""
    g = p.add_argument_group("digital controller and hardware (any of these runs the controller "
                             "sampled, see docs/REPORT.md)")
    g.add_argument("--digital", action="store_true",
                   help="run the case's controller as a sampled controller (zero-order hold)")
    g.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="controller sample rate (default 100 kHz for chapters 3-4, "
                   "the adaptive rate --sample-rate for chapter 5)")
    g.add_argument("--torque-limit", default=None, metavar="T1,T2",
                   help="motor saturation per joint, N m (one value: both joints)")
    g.add_argument("--motor-lag", type=float, default=0.0, metavar="TAU",
                   help="first-order motor lag time constant, s")
    g.add_argument("--delay", type=float, default=0.0, metavar="D",
                   help="pure delay from controller to motors, s (up to 64 sample periods)")
    g.add_argument("--observer", choices=("luenberger", "kalman", "ekf"), default=None,
                   help="read only encoders and root strain gauges and estimate q, q' (ekf: "
                   "extended Kalman filter, gain from the Jacobian at the estimate)")
    g.add_argument("--observer-scope", choices=("all", "stabiliser"), default="all",
                   help="with --observer: every law and the switch read the estimate (default), "
                   "or only the stabiliser")
    g.add_argument("--noise-theta", type=float, default=0.0, metavar="RAD",
                   help="encoder noise standard deviation, rad (with --observer)")
    g.add_argument("--noise-strain", type=float, default=0.0, metavar="PER_M",
                   help="strain-gauge noise standard deviation as root curvature, 1/m")
    g.add_argument("--quant-theta", type=float, default=0.0, metavar="RAD",
                   help="encoder resolution, rad per count")
    g.add_argument("--quant-strain", type=float, default=0.0, metavar="PER_M",
                   help="strain-gauge resolution, 1/m per count")
    g.add_argument("--noise-seed", type=int, default=0, help="seed of the sensor noise (default 0)")


def _torque_limit(text):
    if text is None:
        return None
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise UsageError(f"--torque-limit expects T or T1,T2 in N m, got {text!r}") from None
    if len(vals) == 1:
        vals *= 2
    if len(vals) != 2:
        raise UsageError(f"--torque-limit expects T or T1,T2 in N m, got {text!r}")
    return tuple(vals)


def hardware_from_args(args, case, default_rate_ch5: float):
    """The :class:`.Hardware` the options ask for, or None when none is given."""
    from .hardware import DEFAULT_CONTROL_RATE, Hardware
    from .sensors import Sensors
    given = (args.digital or args.control_rate is not None or args.torque_limit is not None
             or args.motor_lag or args.delay or args.observer is not None
             or any(getattr(args, name) for name in _SENSOR_OPTIONS))
    if not given:
        return None
    rate = args.control_rate
    if rate is None:
        rate = DEFAULT_CONTROL_RATE if case.chapter in (3, 4) else default_rate_ch5
    try:
        sensors = Sensors(**{name: getattr(args, name) for name in _SENSOR_OPTIONS},
                          seed=args.noise_seed)
        return Hardware(sample_rate=rate, torque_limit=_torque_limit(args.torque_limit),
                        motor_lag=args.motor_lag, delay=args.delay, observer=args.observer,
                        sensors=sensors, observer_scope=args.observer_scope)
    except ValueError as exc:
        raise UsageError(str(exc).replace("sample_rate", "--control-rate")) from None
