"""``flexarm robustness``: the stable range of a design, linear verdict beside simulation.

For each plant value of one varied parameter (with linked ones, e.g. J_p = m_p/4) the
closed loop is linearised at the plant's terminal state z*(plant) with the gain F of the
design arm and the *plant* model:

* chapters 3-4: (3.23) evaluated with the plant's parameters (the inversion uses the
  plant model, MODEL.md), A_tilde - B_tilde F_design;
* chapter 5: the plant with servo-compensator (5.22), A - B F_design;
* a case whose stabiliser is ``off`` has no F: A_tilde alone.

The largest real part of the eigenvalues gives the linear verdict; the sweep's
simulated outcome on the same grid stands beside it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .params import ArmParams

__all__ = ["closed_loop_max_real", "linear_map", "intervals", "robustness", "robustness_figure",
           "sweep_figures"]


def _design(model, case, design: ArmParams, stabiliser_opts=(2.0, 2.0, "place")):
    from .simulate import _inverse_design, _plant_design
    if case.chapter in (3, 4):
        return _inverse_design(model, design, case.elastic_shift, case.elastic_poles)
    return _plant_design(model, design, *stabiliser_opts)


def closed_loop_max_real(model, case, plant: ArmParams, F) -> float:
    """max Re eig of the closed loop linearised at z*(plant) with the plant model and gain F."""
    from .command import tracking_gains
    from .simulate import THETA_STAR, TRACKING_POLES
    z_star, _ = model.equilibrium(THETA_STAR, plant)
    if case.chapter in (3, 4):
        A, B = model.linearize_inverse(z_star, plant, *tracking_gains(TRACKING_POLES))
    else:
        A, B = model.linearize_plant(z_star, plant)
    Acl = A if F is None else A - B @ F
    return float(np.max(np.linalg.eigvals(Acl).real))


def linear_map(case, points, n=2, base=None, design=None, basis="clamped-free") -> list[float]:
    """Largest real part for each point (a dict of plant parameters over ``base``)."""
    from .cases import get_case
    from .model import load_model
    case = get_case(case) if isinstance(case, str) else case
    model = load_model(n, basis=basis)
    base = base or ArmParams.nominal().replace(**case.plant)
    d = _design(model, case, design or ArmParams.nominal())
    F = None if case.stabiliser == "off" else d.F
    return [closed_loop_max_real(model, case, base.replace(**p), F) for p in points]


def intervals(x, good) -> list[list[float]]:
    """Maximal runs of consecutive grid values (sorted x) where ``good`` holds, as [lo, hi]."""
    order = np.argsort(x)
    x, good = np.asarray(x, float)[order], np.asarray(good, bool)[order]
    out, start = [], None
    for i, g in enumerate(good):
        if g and start is None:
            start = i
        if start is not None and (not g or i == len(x) - 1):
            end = i if g else i - 1
            out.append([float(x[start]), float(x[end])])
            start = None
    return out


def _crossings(x, y) -> list[float]:
    """Payloads where the max real part crosses zero, by linear interpolation on the grid."""
    order = np.argsort(x)
    x, y = np.asarray(x, float)[order], np.asarray(y, float)[order]
    out = []
    for i in range(len(x) - 1):
        if (y[i] < 0) != (y[i + 1] < 0):
            out.append(float(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i])))
    return out


def robustness(case, vary, links=(), *, n=2, design=None, out=None, workers=None,
               scheduler=None, progress=None, simulate=True, t_end=None,
               basis="clamped-free") -> dict:
    """Linear verdicts and (``simulate=True``) the sweep's outcomes over one varied parameter."""
    from .cases import get_case
    from .sweep import make_points, run_sweep
    case = get_case(case) if isinstance(case, str) else case
    base = ArmParams.nominal().replace(**case.plant)
    cols, points = make_points([vary], links, base=base)
    max_re = linear_map(case, points, n, base, design, basis)
    x = [p[vary.name] for p in points]
    stable = [m < 0 for m in max_re]
    rows = [{"point": i, **p, "max_real": m, "linear": "stable" if s else "unstable"}
            for i, (p, m, s) in enumerate(zip(points, max_re, stable))]
    report = {"case": case.id, "n": n, "basis": basis, "vary": vary.name, "linked": cols[1:],
              "stable_intervals": intervals(x, stable), "zero_crossings": _crossings(x, max_re)}
    if simulate:
        sw = run_sweep(case, [vary], links, n=n, base=base, design=design, out=out,
                       workers=workers, scheduler=scheduler, progress=progress,
                       options={**({"t_end": t_end} if t_end is not None else {}),
                                **({"basis": basis} if basis != "clamped-free" else {})} or None)
        by_point = {r["point"]: r for r in sw.rows}
        for r in rows:
            sim = by_point.get(r["point"])
            r["outcome"] = sim["outcome"] if sim else None
            # settled: bounded and at rest at theta* (t_settle, INTERFACE.md) within t_end
            r["settled"] = None if sim is None else sim["t_settle"] is not None
        done = [r for r in rows if r["outcome"] is not None]
        xs = [r[vary.name] for r in done]
        report["captured_intervals"] = intervals(xs, [r["outcome"] == "ok" for r in done])
        report["settled_intervals"] = intervals(xs, [r["settled"] for r in done])
        report["agree"] = sum((r["linear"] == "stable") == (r["outcome"] == "ok") for r in done)
        report["agree_settled"] = sum((r["linear"] == "stable") == r["settled"] for r in done)
        report["compared"] = len(done)
        report["sweep_table"] = str(sw.path) if sw.path else None
        report["interrupted"] = sw.interrupted
    report["points"] = rows
    if out is not None:
        report["table"] = str(_write_table(rows, cols, simulate, Path(out), case.id))
        report["plot"] = str(_save_plot(rows, vary.name, case.id, report, Path(out)))
    return report


def _write_table(rows, cols, simulate, out_dir, cid):
    import csv
    import io
    from .output import atomic_write
    columns = ["point", *cols, "max_real", "linear"] + (["outcome", "settled"] if simulate else [])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r.get(c) is None else (repr(r[c]) if isinstance(r[c], float) else r[c])
                    for c in columns])
    return atomic_write(out_dir / f"robustness-{cid}.csv", buf.getvalue())


def robustness_figure(rows, name, cid, report):
    import matplotlib.pyplot as plt
    from . import plots  # noqa: F401  (Agg backend)
    rows = sorted(rows, key=lambda r: r[name])
    x = np.array([r[name] for r in rows])
    y = np.array([r["max_real"] for r in rows])
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.plot(x, y, "-", color="C0", lw=1.2, label="max Re eig, linearised closed loop")
    oc = [r.get("outcome") for r in rows]
    ok = np.array([o == "ok" and r.get("settled") for o, r in zip(oc, rows)])
    slow = np.array([o == "ok" and not r.get("settled") for o, r in zip(oc, rows)])
    if slow.any():
        ax.plot(x[slow], y[slow], "s", mfc="none", color="orange", ms=5,
                label="simulated: bounded, not settled by t_end")
    bad = np.array([o is not None and o != "ok" for o in oc])
    if ok.any():
        ax.plot(x[ok], y[ok], "o", mfc="none", color="g", ms=5, label="simulated: captured (settled)")
    if bad.any():
        ax.plot(x[bad], y[bad], "x", color="r", ms=7, label="simulated: unbounded")
    for c in report.get("zero_crossings", []):
        ax.axvline(c, color="C0", ls=":", lw=1)
    for lo, hi in report.get("stable_intervals", []):
        ax.axvspan(lo, hi, color="g", alpha=0.07)
    ax.set_xlabel(name)
    ax.set_ylabel("largest real part (1/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"case {cid}: design F on the plant; shaded: linearly stable", fontsize=10)
    fig.tight_layout()
    return fig


def _save_plot(rows, name, cid, report, out_dir):
    from .output import save_figure
    return save_figure(robustness_figure(rows, name, cid, report),
                       out_dir / f"robustness-{cid}-{name}.png")


# --- sweep figures (flexarm sweep) -------------------------------------------------------------------------------

_PLOTTED = (("thd_m", "peak joint rate (deg/s)"), ("u_m", "peak torque (N m)"),
            ("ue_m", "peak tip deflection (cm)"), ("the_m", "peak tracking error (deg)"))


def _boundaries(x, ok):
    """Midpoints between neighbouring sorted values whose outcomes differ."""
    return [(x[i] + x[i + 1]) / 2 for i in range(len(x) - 1) if ok[i] != ok[i + 1]]


def _plot_1d(res, name):
    import matplotlib.pyplot as plt
    rows = sorted(res.rows, key=lambda r: r[name])
    x = np.array([r[name] for r in rows])
    ok = np.array([r["outcome"] == "ok" for r in rows])
    fig, axes = plt.subplots(5, 1, figsize=(7, 11), sharex=True)
    for ax, (m, label) in zip(axes, _PLOTTED):
        for j, c in ((1, "C0"), (2, "C1")):
            y = np.array([r[f"{m}_{j}"] for r in rows], float)
            ax.plot(x[ok], y[ok], ".-", color=c, lw=1, ms=4, label=f"joint {j}")
            if (~ok).any():
                ax.plot(x[~ok], y[~ok], "x", color="r", ms=6,
                        label="unbounded" if j == 1 else None)
        ax.set_ylabel(label, fontsize=8)
    ts = np.array([np.nan if r["t_settle"] is None else r["t_settle"] for r in rows])
    axes[4].plot(x, ts, ".-", color="C2", lw=1, ms=4)
    axes[4].set_ylabel("t_settle (s)", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
        for b in _boundaries(x, ok):
            ax.axvline(b, color="r", ls="--", lw=1)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel(name)
    n_ok = int(ok.sum())
    fig.suptitle(f"sweep of case {res.case} over {name}: {n_ok} captured, {len(ok) - n_ok} "
                 "unbounded (red x; dashed: outcome changes)", fontsize=9)
    fig.tight_layout()
    return fig


def _edges(c):
    c = np.asarray(c, float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[:-1] + c[1:]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _plot_2d(res, xname, yname):
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    xs = np.unique([r[xname] for r in res.rows])
    ys = np.unique([r[yname] for r in res.rows])
    xi = {v: i for i, v in enumerate(xs)}
    yi = {v: i for i, v in enumerate(ys)}
    xe, ye = _edges(xs), _edges(ys)
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    for ax, (m, label) in zip(axes.ravel(), _PLOTTED):
        grid = np.full((len(ys), len(xs)), np.nan)
        bad = np.zeros_like(grid, bool)
        for r in res.rows:
            grid[yi[r[yname]], xi[r[xname]]] = r[f"{m}_1"]
            bad[yi[r[yname]], xi[r[xname]]] = r["outcome"] != "ok"
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_array(grid, bad | np.isnan(grid)),
                             shading="flat", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=f"{label}, joint 1")
        for iy, ix in zip(*np.nonzero(bad)):
            ax.add_patch(Rectangle((xe[ix], ye[iy]), xe[ix + 1] - xe[ix], ye[iy + 1] - ye[iy],
                                   fill=False, hatch="xx", edgecolor="r", lw=0))
        ax.set_xlabel(xname)
        ax.set_ylabel(yname)
    fig.suptitle(f"sweep of case {res.case}: joint-1 peaks; hatched red = unbounded", fontsize=10)
    fig.tight_layout()
    return fig


def _plot_scatter(res, xname, yname):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5.5))
    ok = [r for r in res.rows if r["outcome"] == "ok"]
    bad = [r for r in res.rows if r["outcome"] != "ok"]
    sc = ax.scatter([r[xname] for r in ok], [r[yname] for r in ok], c=[r["u_m_1"] for r in ok],
                    cmap="viridis", s=25)
    if ok:
        fig.colorbar(sc, ax=ax, label="peak torque, joint 1 (N m)")
    ax.plot([r[xname] for r in bad], [r[yname] for r in bad], "x", color="r", label="unbounded")
    ax.set_xlabel(xname)
    ax.set_ylabel(yname)
    ax.legend(fontsize=8)
    ax.set_title(f"sweep of case {res.case} (Monte-Carlo)", fontsize=10)
    fig.tight_layout()
    return fig


def sweep_figures(res, varied: list[str], out_dir, grid: bool = True) -> list[Path]:
    """One figure per varied parameter (1 or 3+ varied), or a colour map for two on a grid."""
    from .output import save_figure
    from . import plots  # noqa: F401  (selects the Agg backend)
    if not res.rows:
        return []
    out_dir = Path(out_dir)
    if len(varied) == 2:
        fig = _plot_2d(res, *varied) if grid else _plot_scatter(res, *varied)
        return [save_figure(fig, out_dir / f"sweep-{res.case}-{varied[0]}-{varied[1]}.png")]
    return [save_figure(_plot_1d(res, name), out_dir / f"sweep-{res.case}-{name}.png")
            for name in varied]
