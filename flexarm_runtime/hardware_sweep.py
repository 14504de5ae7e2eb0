"""How much real hardware a design tolerates: delay, motor lag, sample rate, sensor noise.

:func:`hardware_limit` runs a case on a grid of one hardware setting and then
bisects between the last tolerated and the first failing grid value.  A value
is *tolerated* when the run is bounded and settles at theta* within t_end
(``t_settle``, INTERFACE.md); the grid is ordered from mild to severe, so the
limit is the largest delay / lag / noise, or the lowest rate, that still settles.
"""
from __future__ import annotations

from dataclasses import replace

from .hardware import Hardware

__all__ = ["HARDWARE_SETTINGS", "with_setting", "hardware_limit", "hardware_limit_figure"]

#: Hardware settings a sweep may vary: name -> (unit, larger is more severe).
HARDWARE_SETTINGS = {
    "delay": ("s", True),
    "motor_lag": ("s", True),
    "control_rate": ("Hz", False),
    "noise_theta": ("rad", True),
    "noise_strain": ("1/m", True),
}


def with_setting(hw: Hardware, name: str, value: float) -> Hardware:
    """``hw`` with one setting of :data:`HARDWARE_SETTINGS` changed (validated)."""
    if name not in HARDWARE_SETTINGS:
        raise ValueError(f"unknown hardware setting {name!r}; allowed: {', '.join(HARDWARE_SETTINGS)}")
    if name == "control_rate":
        # bisection midpoints: whole kHz above 1 kHz (the record grid needs it)
        rate = float(value) if value <= 1000 else 1000.0 * round(value / 1000.0)
        return replace(hw, sample_rate=rate)
    if name in ("noise_theta", "noise_strain"):
        return replace(hw, sensors=replace(hw.sensors, **{name: float(value)}))
    return replace(hw, **{name: float(value)})


def _verdict(task):
    from .simulate import simulate
    case, n, hw, t_end, opts = task
    m = simulate(case, n=n, hardware=hw, t_end=t_end, compare=False, **opts).metrics
    return m["outcome"], m["t_settle"], m["t_unbounded"]


def hardware_limit(case: str, name: str, values, hardware: Hardware | None = None, *, n: int = 2,
                   t_end: float | None = None, refine: int = 5, workers: int = 1,
                   sim_options: dict | None = None) -> dict:
    """Simulate ``case`` over ``values`` of setting ``name`` and locate where it stops settling.

    Returns a dict with the grid rows (value, outcome, t_settle, t_unbounded),
    ``limit`` (the largest tolerated severity found, refined by ``refine``
    bisection steps; None if the mildest value already fails) and ``bracket``
    (tolerated, failing) values.
    """
    if name not in HARDWARE_SETTINGS:
        raise ValueError(f"unknown hardware setting {name!r}; allowed: {', '.join(HARDWARE_SETTINGS)}")
    hardware = hardware or Hardware()
    unit, severe_up = HARDWARE_SETTINGS[name]
    values = sorted(map(float, values), reverse=not severe_up)
    hws = [with_setting(hardware, name, v) for v in values]     # validate before running
    opts = sim_options or {}
    results = {}
    if workers > 1 and len(hws) > 1:
        serial = _pool_in_order(hws, case, n, t_end, opts, workers)
    else:
        serial = [_verdict((case, n, hw, t_end, opts)) for hw in hws]
    for v, r in zip(values, serial):
        results[v] = r
    ok = [results[v][0] == "ok" and results[v][1] is not None for v in values]
    bracket = None
    limit = None
    if ok[0]:
        first_bad = next((i for i, good in enumerate(ok) if not good), None)
        if first_bad is None:
            limit = values[-1]
        else:
            lo, hi = values[first_bad - 1], values[first_bad]
            for _ in range(refine):
                mid = 0.5 * (lo + hi)
                r = _verdict((case, n, with_setting(hardware, name, mid), t_end, opts))
                results[mid] = r
                if r[0] == "ok" and r[1] is not None:
                    lo = mid
                else:
                    hi = mid
            limit, bracket = lo, (lo, hi)
    rows = [{"value": v, "outcome": results[v][0], "t_settle": results[v][1],
             "t_unbounded": results[v][2]} for v in sorted(results, reverse=not severe_up)]
    return {"case": case, "setting": name, "unit": unit, "n": n, "rows": rows, "limit": limit,
            "bracket": bracket, "hardware": hardware.summary()}


def _pool_in_order(hws, case, n, t_end, opts, workers):
    """Run the grid in a process pool and return the verdicts in grid order."""
    from .parallel import run_pool
    tasks = [(i, (case, n, hw, t_end, opts)) for i, hw in enumerate(hws)]
    got = {}
    run_pool(_indexed_verdict, tasks, workers, lambda r: got.__setitem__(r[0], r[1]))
    return [got[i] for i in range(len(hws))]


def _indexed_verdict(task):
    i, inner = task
    return i, _verdict(inner)


def hardware_limit_figure(reports: list[dict], path):
    """t_settle (s) against the setting for one or more :func:`hardware_limit` reports.

    Runs that stay bounded without settling sit on the top edge (t_end), diverged
    ones are crosses on the axis; the dotted lines mark each limit.
    """
    from pathlib import Path
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .output import save_figure
    fig, ax = plt.subplots(figsize=(6.5, 4))
    top = 1.1 * max(r["t_settle"] or 0 for rep in reports for r in rep["rows"]) or 1.0
    for i, rep in enumerate(reports):
        rows = sorted(rep["rows"], key=lambda r: r["value"])
        c = f"C{i}"
        x = [r["value"] for r in rows]
        y = [r["t_settle"] if r["t_settle"] is not None else (top if r["outcome"] == "ok" else 0)
             for r in rows]
        ax.plot(x, y, "o-", color=c, label=f"{rep['case']} ({rep['hardware'].get('control_rate_hz', 0):g} Hz)")
        bad = [r["value"] for r in rows if r["outcome"] != "ok"]
        ax.plot(bad, [0] * len(bad), "x", color=c, ms=9)
        if rep["limit"] is not None:
            ax.axvline(rep["limit"], color=c, ls=":", lw=1)
    name = reports[0]["setting"]
    ax.set_xlabel(f"{name} ({reports[0]['unit']})")
    ax.set_ylabel("t_settle (s); top: bounded, not settled; x: diverged")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"settling against {name}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, Path(path))
