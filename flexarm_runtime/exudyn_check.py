"""Independent finite-element check of the assumed-mode model against Exudyn (issue 7, part 4).

Three comparisons at theta* = (90, 60) deg on the nominal arm, Exudyn's arm being
:mod:`.exudyn_arm` (ANCF cables, geometrically exact):

- **locked joints, gravity-loaded static state**: our ``m.locked_frequencies(z*, p)``
  with ``z*`` from ``m.equilibrium`` beside Exudyn's eigenvalues linearised about its
  own static solution under g, for n = 1 ... n_max;
- **torque-free joints, g = 0** (the free plant's elastic frequencies, from our
  ``linearize_plant`` about the undeformed state) beside Exudyn with pinned joints:
  the basis of the released arm, which governs the release histories;
- **release**: the gravity-loaded static state with the joints held; at t = 0 both
  joint torques vanish (gravity stays on); MODEL.md's tip deflections u_e1, u_e2
  (w_i(L_i) in link i's undeformed frame, i.e. normal to link i's root tangent) over
  ``t_end`` from our ``forward_dynamics`` (CVODES through :mod:`.integrate`) beside
  Exudyn's generalized-alpha solution; error = ||u - u_ref||_2 / ||u_ref||_2 over
  the 1 ms samples of a time window.

Exudyn is imported lazily (:func:`.exudyn_arm.require_exudyn`).
"""
from __future__ import annotations

import tempfile

import numpy as np

from .exudyn_arm import DEFAULT_ELEMENTS, exudyn_frequencies, exudyn_release, build_arm, require_exudyn
from .params import ArmParams

__all__ = ["THETA_STAR_DEG", "RELEASE_NS", "LOWPASS_HZ", "load_models", "locked_table",
           "free_table", "our_release", "history_errors", "release_comparison", "run_check", "format_check", "plot_release"]

THETA_STAR_DEG = (90.0, 60.0)
#: Numbers of modes whose release histories are compared.
RELEASE_NS = (2, 4)
#: Low-pass (Hz) of the second release comparison: keeps the first elastic mode of the
#: free arm (52 rad/s = 8.2 Hz in Exudyn) and drops the content that Exudyn's own
#: dt / 2 check shows is not converged (28 % on u_e1 unfiltered, 7 % filtered).
LOWPASS_HZ = 10.0


def load_models(ns, root, models: dict | None = None, basis: str | None = None) -> dict:
    """``{n: Model}`` for ``ns``: given ones, the committed/current ones, else derived into ``root``."""
    from derive.basis import DEFAULT_BASIS
    from .validate import model_for
    models = dict(models or {})
    for n in ns:
        if int(n) not in models:
            models[int(n)] = model_for(int(n), basis or DEFAULT_BASIS, root=root)
    return models


def _rows(ours: dict, ref: np.ndarray) -> list[dict]:
    rows = []
    for n, w in sorted(ours.items()):
        w = np.asarray(w, float)[:ref.size]
        rows.append({"n": int(n), "ours": w.tolist(),
                     "rel_error": (w / ref[:w.size] - 1.0).tolist()})
    return rows


def locked_table(models: dict, p: ArmParams | None = None, elements: int = DEFAULT_ELEMENTS,
                 gravity: bool = True, count: int = 4) -> dict:
    """Locked-joint frequencies (rad/s) at theta*, ours for each model beside Exudyn's.

    ``gravity``: both about their gravity-loaded static states; else g = 0 in both
    (then ``fem.py``'s frame model is the third opinion).  Returns ``{"exudyn": [...],
    "exudyn_tip": [u_e1, u_e2], "rows": [{"n", "ours", "rel_error", "tip"}]}``.
    """
    p = p or ArmParams.nominal()
    theta = np.radians(THETA_STAR_DEG)
    q = p if gravity else p.replace(g=0.0)
    ref = exudyn_frequencies(theta, p, elements, gravity=gravity, count=count)
    ours, tips = {}, {}
    for n, m in models.items():
        z, _ = m.equilibrium(theta, q)
        ours[n], tips[n] = m.locked_frequencies(z, q)[:count], m.tip_deflection(z, q)
    rows = _rows(ours, ref["omega"])
    for r in rows:
        r["tip"] = np.asarray(tips[r["n"]], float).tolist()
    return {"gravity": bool(gravity), "elements": int(elements), "exudyn": ref["omega"].tolist(),
            "exudyn_tip": np.asarray(ref["tip"], float).tolist(), "rows": rows}


def _exudyn_free(theta, p, elements, count):
    exu = require_exudyn()
    arm = build_arm(theta, p, elements, locked=False, gravity=False)
    lam, _ = arm.mbs.ComputeODE2Eigenvalues(exu.SimulationSettings(), useSparseSolver=False,
                                            numberOfEigenvalues=0, convert2Frequencies=False,
                                            useAbsoluteValues=True)
    w = np.sqrt(np.sort(np.abs(np.asarray(lam, float))))
    return w[w > 1.0][:count]  # drops the two rigid-body (joint) modes


def _free_elastic(m, theta, p):
    z = np.r_[theta, np.zeros(2 * m.n)]
    A, _ = m.linearize_plant(z, p)
    w = np.sort(np.abs(np.linalg.eigvals(A).imag))[::2]
    return w[w > 1.0]


def free_table(models: dict, p: ArmParams | None = None, elements: int = DEFAULT_ELEMENTS,
               count: int = 4) -> dict:
    """Torque-free joints, g = 0: elastic frequencies (rad/s) of the free arm at theta*."""
    p = (p or ArmParams.nominal()).replace(g=0.0)
    theta = np.radians(THETA_STAR_DEG)
    ref = _exudyn_free(theta, p, elements, count)
    ours = {n: _free_elastic(m, theta, p)[:count] for n, m in models.items()}
    return {"elements": int(elements), "exudyn": ref.tolist(), "rows": _rows(ours, ref)}


def our_release(model, p: ArmParams | None = None, t_end: float = 2.0, dt: float = 1e-3,
                rtol: float = 1e-10) -> dict:
    """Our release history: from ``m.equilibrium`` at theta*, u = 0, gravity on, CVODES.

    Returns ``{"t", "u_e1", "u_e2", "theta1", "theta2", "energy_drift"}`` on the grid ``dt``.
    """
    import casadi as ca
    from .integrate import ContinuousLoop, run_continuous
    p = p or ArmParams.nominal()
    k = model.k
    z0, _ = model.equilibrium(np.radians(THETA_STAR_DEG), p)
    x, P = ca.SX.sym("x", 2 * k), ca.SX.sym("p", len(p.as_vector()))
    fd = model.casadi_function("forward_dynamics")
    tip = model.casadi_function("tip_deflection")
    loop = ContinuousLoop(x=x, p=P, ode=ca.vertcat(x[k:], fd(x[:k], x[k:], ca.DM.zeros(2), P)),
                          outputs={"tip": tip(x[:k], P)}, bound=ca.SX(0.0), rtol=rtol, atol=rtol)
    seg = run_continuous(loop, np.r_[z0, np.zeros(k)], p.as_vector(), 0.0, float(t_end),
                         dt=dt, use_event=False)
    if seg.stop != "end":
        raise RuntimeError(f"our release integration stopped at t = {seg.t_stop:.4g} s ({seg.stop})")
    out = loop.evaluate_outputs(seg.X.T, p.as_vector())["tip"]
    e = [sum(model.energy(s[:k], s[k:], p)) for s in seg.X[::50]]
    return {"t": seg.t, "u_e1": out[:, 0], "u_e2": out[:, 1], "theta1": seg.X[:, 0],
            "theta2": seg.X[:, 1], "energy_drift": float(np.max(np.abs(np.subtract(e, e[0]))))}


def _rel(u, ref) -> float:
    return float(np.linalg.norm(u - ref) / np.linalg.norm(ref))


def _lowpass(h: dict, hz: float) -> dict:
    """u_e1, u_e2 through a zero-phase 4th-order Butterworth low-pass at ``hz`` (uniform t)."""
    from scipy.signal import butter, sosfiltfilt
    fs = 1.0 / float(np.median(np.diff(h["t"])))
    sos = butter(4, hz, fs=fs, output="sos")
    return {**h, "u_e1": sosfiltfilt(sos, h["u_e1"]), "u_e2": sosfiltfilt(sos, h["u_e2"])}


def history_errors(ours: dict, ref: dict, windows, lowpass_hz: float | None = None) -> list[dict]:
    """Relative L2 errors of u_e1, u_e2 and of theta1 - theta1(0) over ``[0, T]`` per T.

    ``lowpass_hz``: compare the tip histories after a zero-phase low-pass at that
    frequency (both filtered over their whole length before windowing).
    """
    if lowpass_hz:
        ours, ref = _lowpass(ours, lowpass_hz), _lowpass(ref, lowpass_hz)
    out = []
    for T in windows:
        i = ours["t"] <= T + 1e-9
        t = ours["t"][i]
        row = {"window_s": float(T)}
        for key in ("u_e1", "u_e2"):
            row[key] = _rel(ours[key][i], np.interp(t, ref["t"], ref[key]))
        th = np.interp(t, ref["t"], ref["theta1"])
        row["theta1"] = _rel(ours["theta1"][i] - ours["theta1"][0], th - th[0])
        out.append(row)
    return out


def release_comparison(models: dict, p: ArmParams | None = None, t_end: float = 2.0,
                       elements: int = DEFAULT_ELEMENTS, dt: float = 1e-4,
                       windows=None, check_dt: bool = True) -> dict:
    """Release histories, ours for each model beside Exudyn, with relative errors per window.

    ``check_dt``: also run Exudyn at ``dt / 2`` and report the same error between its
    two solutions (how well the reference itself is converged).
    """
    p = p or ArmParams.nominal()
    theta = np.radians(THETA_STAR_DEG)
    windows = sorted({float(w) for w in (windows or (0.05, 0.3, t_end)) if w <= t_end})
    ref = exudyn_release(theta, p, t_end, dt, elements)
    result = {"t_end": float(t_end), "elements": int(elements), "dt": float(dt),
              "windows": windows, "exudyn": ref, "ours": {}, "errors": {}}
    lp = LOWPASS_HZ if t_end >= 0.5 else None
    result["lowpass_hz"], result["errors_lowpass"] = lp, {}
    if check_dt:
        half = exudyn_release(theta, p, t_end, dt / 2, elements)
        result["exudyn_dt_errors"] = history_errors(ref, half, windows)
        if lp:
            result["exudyn_dt_errors_lowpass"] = history_errors(ref, half, windows, lp)
    for n, m in sorted(models.items()):
        h = our_release(m, p, t_end)
        result["ours"][int(n)] = h
        result["errors"][int(n)] = history_errors(h, ref, windows)
        if lp:
            result["errors_lowpass"][int(n)] = history_errors(h, ref, windows, lp)
    return result


def run_check(n_max: int = 5, elements: int = DEFAULT_ELEMENTS, t_end: float = 2.0,
              models: dict | None = None, release: bool = True,
              release_elements: int = 8, basis: str | None = None) -> dict:
    """Everything :func:`format_check` prints: the three tables and the release errors.

    ``elements`` per link for the eigenvalue problems, ``release_elements`` for the
    (much longer) release run; models for n other than 2 are derived into a
    temporary folder unless given in ``models``; ``basis`` names the mode basis
    (:mod:`derive.basis`, default clamped-free).
    """
    require_exudyn()
    with tempfile.TemporaryDirectory(prefix="flexarm-exudyn-") as tmp:
        ns = sorted(set(range(1, n_max + 1)) | (set(RELEASE_NS) if release else set()))
        models = load_models(ns, tmp, models, basis)
        table = {n: models[n] for n in range(1, n_max + 1)}
        out = {"theta_deg": list(THETA_STAR_DEG), "basis": models[ns[0]].basis,
               "locked_gravity": locked_table(table, elements=elements, gravity=True),
               "locked_g0": locked_table(table, elements=elements, gravity=False),
               "free_g0": free_table(table, elements=elements)}
        from .fem import fe_frequencies
        out["fem_g0"] = fe_frequencies(np.radians(THETA_STAR_DEG), ArmParams.nominal(),
                                       80, count=4).tolist()
        try:  # fem.py's geometric stiffness on the undeformed geometry (newer fem.py)
            out["fem_gravity"] = fe_frequencies(np.radians(THETA_STAR_DEG), ArmParams.nominal(),
                                                80, count=4, gravity=True).tolist()
        except TypeError:
            pass
        if release:
            out["release"] = release_comparison({n: models[n] for n in RELEASE_NS},
                                                t_end=t_end, elements=release_elements)
    return out


def _table(block: dict, title: str) -> list[str]:
    ref = block["exudyn"]
    lines = [title, "", "| n | " + " | ".join(f"ω{j + 1} (rad/s) | err{j + 1}"
                                             for j in range(len(ref))) + " |",
             "|---|" + "---:|---:|" * len(ref),
             "| Exudyn | " + " | ".join(f"{w:.4f} | —" for w in ref) + " |"]
    for r in block["rows"]:
        cells = [f"{w:.4f} | {100 * e:+.2f} %" for w, e in zip(r["ours"], r["rel_error"])]
        cells += ["— | —"] * (len(ref) - len(cells))
        lines.append(f"| {r['n']} | " + " | ".join(cells) + " |")
    return lines + [""]


def format_check(res: dict) -> str:
    """Markdown text of :func:`run_check`'s result."""
    lg = res["locked_gravity"]
    lines = [f"Mode basis: {res.get('basis', 'clamped-free')}", ""]
    lines += _table(lg, f"Locked joints at θ* = (90, 60) deg, gravity-loaded static state "
                   f"(Exudyn: {lg['elements']} ANCF elements per link, linearised about its "
                   f"static solution):")
    tip = lg["exudyn_tip"]
    lines += [f"Static tip deflections: Exudyn ({100 * tip[0]:.4f}, {100 * tip[1]:.4f}) cm; "
              + "; ".join(f"n={r['n']} ({100 * r['tip'][0]:.4f}, {100 * r['tip'][1]:.4f})"
                          for r in lg["rows"]), ""]
    if "fem_gravity" in res:
        ex, fe = np.array(lg["exudyn"]), np.array(res["fem_gravity"])[:len(lg["exudyn"])]
        lines += ["Exudyn vs fem.py with gravity (fem.py: geometric stiffness of the axial "
                  "forces on the undeformed geometry): "
                  + ", ".join(f"{w:.4f} / {f:.4f} ({100 * (w / f - 1):+.2f} %)"
                              for w, f in zip(ex, fe)), ""]
    lines += _table(res["locked_g0"], "Locked joints, g = 0:")
    if "fem_g0" in res:
        ex = np.array(res["locked_g0"]["exudyn"])
        fe = np.array(res["fem_g0"])[:ex.size]
        lines += ["Exudyn vs fem.py (80 frame elements per link), g = 0: "
                  + ", ".join(f"{w:.5f} / {f:.5f} ({(w / f - 1):+.1e})"
                              for w, f in zip(ex, fe)), ""]
    lines += _table(res["free_g0"], "Torque-free joints, g = 0 (elastic modes of the free arm):")
    rel = res.get("release")
    if rel:
        lines += [f"Release from the gravity-loaded static state, joints torque-free, "
                  f"{rel['t_end']:g} s (Exudyn {rel['elements']} elements/link, "
                  f"dt = {rel['dt']:g} s): relative L2 error of the histories", "",
                  "| n | window | u_e1 | u_e2 | θ1 − θ1(0) |", "|---|---|---:|---:|---:|"]
        rows = [(f"{n}", e) for n, errs in rel["errors"].items() for e in errs]
        rows += [("Exudyn dt/2", e) for e in rel.get("exudyn_dt_errors") or []]
        lp = rel.get("lowpass_hz")
        if lp:
            rows += [(f"{n}, {lp:g} Hz low-pass", e)
                     for n, errs in rel["errors_lowpass"].items() for e in errs]
            rows += [(f"Exudyn dt/2, {lp:g} Hz low-pass", e)
                     for e in rel.get("exudyn_dt_errors_lowpass") or []]
        for label, e in rows:
            lines.append(f"| {label} | 0–{e['window_s']:g} s | {100 * e['u_e1']:.1f} % | "
                         f"{100 * e['u_e2']:.1f} % | {100 * e['theta1']:.2f} % |")
        lines.append("")
    return "\n".join(lines)


def plot_release(res: dict, path, zoom: float = 0.3) -> str:
    """Figure of the release: tips over 0-``zoom`` s raw (left), the whole run low-passed
    (right, tips) and theta1 (bottom); returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rel = res["release"]
    lp = rel.get("lowpass_hz") or LOWPASS_HZ
    runs = [("Exudyn", rel["exudyn"], dict(color="k", lw=1.3))]
    runs += [(f"ours n={n}", h, dict(lw=0.9)) for n, h in rel["ours"].items()]
    fig, axes = plt.subplots(3, 2, figsize=(12, 9))
    for row, key in enumerate(("u_e1", "u_e2")):
        for label, h, style in runs:
            t, u = np.asarray(h["t"]), 100.0 * np.asarray(h[key])
            i = t <= zoom + 1e-9
            axes[row, 0].plot(t[i], u[i], label=label, **style)
            f = _lowpass({"t": t, "u_e1": u, "u_e2": u}, lp)["u_e1"]
            axes[row, 1].plot(t, f, label=label, **style)
        axes[row, 0].set_ylabel(f"{key} (cm)")
        axes[row, 0].set_title(f"{key}, first {zoom:g} s")
        axes[row, 1].set_title(f"{key}, {lp:g} Hz zero-phase low-pass")
    for label, h, style in runs:
        axes[2, 0].plot(h["t"], np.degrees(h["theta1"]), label=label, **style)
        th = np.interp(rel["exudyn"]["t"], h["t"], h["theta1"])
        if label != "Exudyn":
            axes[2, 1].plot(rel["exudyn"]["t"], np.degrees(th - rel["exudyn"]["theta1"]),
                            label=label, **style)
    axes[2, 0].set_ylabel("θ1 (deg)")
    axes[2, 1].set_ylabel("θ1 − θ1,Exudyn (deg)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    for ax in axes[2]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(loc="lower right", ncol=3, fontsize=8)
    fig.suptitle("Release at θ* = (90, 60) deg from the gravity-loaded static state, joints "
                 f"torque-free ({res.get('basis', 'clamped-free')} basis)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
