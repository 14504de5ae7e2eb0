"""Figures in the spirit of the thesis's Figs. 3-15: theta with theta_c, tracking error,
tip deflections and torques against time, the switching instant marked."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["case_figure", "comparison_figure", "pole_map", "estimation_figure"]


def _mark(ax, result):
    tr = result.trajectory
    if tr.t_switch is not None:
        ax.axvline(tr.t_switch, color="0.5", ls=":", lw=1)
    if tr.outcome != "ok" and tr.t_unbounded is not None:
        ax.axvline(tr.t_unbounded, color="r", ls="--", lw=1)


def _panels(axes, result, style="-", label_suffix=""):
    tr = result.trajectory
    t = tr.t
    for i, c in enumerate(("C0", "C1")):
        axes[0].plot(t, np.degrees(tr.z[:, i]), style, color=c, lw=1.2,
                     label=f"theta{i + 1}{label_suffix}")
        if not label_suffix:
            axes[0].plot(t, np.degrees(tr.theta_c[:, i]), "--", color=c, lw=0.8,
                         label=f"theta_c{i + 1}")
        axes[1].plot(t, np.degrees(tr.z[:, i] - tr.theta_c[:, i]), style, color=c, lw=1)
        axes[2].plot(t, 100 * tr.tip[:, i], style, color=c, lw=1)
        axes[3].plot(t, tr.u[:, i], style, color=c, lw=1)


def _finish(fig, axes, result, title):
    labels = ["joint angle (deg)", "tracking error (deg)", "tip deflection (cm)", "torque (N m)"]
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _mark(ax, result)
    axes[0].legend(fontsize=7, ncol=2, loc="lower right")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def case_figure(result):
    """Four stacked panels of one run; the dotted line is the stabiliser's switching instant."""
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    _panels(axes, result)
    m = result.metrics
    title = (f"case {result.case.id}: {result.case.title} (n = {result.n}"
             + (f", inversion model {result.inversion_model}" if result.inversion_model != "plant" else "")
             + f") - {m['outcome']}"
             + (f" at t = {m['t_unbounded']:.3f} s" if m["outcome"] != "ok" else ""))
    return _finish(fig, axes, result, title)


def comparison_figure(result, other, label: str, other_label: str):
    """Two runs of the same case overlaid (solid: ``result``, dashed: ``other``)."""
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    _panels(axes, other, "--", f" ({other_label})")
    _panels(axes, result, "-", f" ({label})")
    title = (f"case {result.case.id}: {label} ({result.metrics['outcome']}) vs "
             f"{other_label} ({other.metrics['outcome']})")
    return _finish(fig, axes, result, title)


def pole_map(open_poles, closed_poles, title: str = "poles"):
    """Complex-plane map of the open-loop (x) and the closed-loop (o) poles."""
    open_poles = np.asarray(open_poles, complex).ravel()
    closed_poles = np.asarray(closed_poles, complex).ravel()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.plot(open_poles.real, open_poles.imag, "x", color="C3", ms=8, mew=1.5,
            label=f"open loop ({len(open_poles)})")
    ax.plot(closed_poles.real, closed_poles.imag, "o", mfc="none", color="C0", ms=8, mew=1.2,
            label=f"closed loop ({len(closed_poles)})")
    if np.any(np.abs(np.concatenate([open_poles, closed_poles]).imag) > 0):
        ax.set_yscale("symlog", linthresh=10.0)
    ax.set_xlabel("Re (1/s)")
    ax.set_ylabel("Im (rad/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def estimation_figure(result):
    """The observer's error: theta_hat - theta (deg) and tip_hat - tip (cm) against time."""
    e, t = result.estimation_error, result.trajectory.t
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i, c in enumerate(("C0", "C1")):
        axes[0].plot(t, np.degrees(e[:, i]), color=c, lw=0.8, label=f"joint {i + 1}")
        axes[1].plot(t, 100 * e[:, 2 + i], color=c, lw=0.8, label=f"link {i + 1}")
    for ax, lab in zip(axes, ("angle estimate error (deg)", "tip estimate error (cm)")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        _mark(ax, result)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t (s)")
    hw = result.hardware
    fig.suptitle(f"case {result.case.id}: {hw.observer} observer at {hw.sample_rate:g} Hz, "
                 f"sensor noise {hw.sensors.noise_theta:g} rad, {hw.sensors.noise_strain:g} 1/m",
                 fontsize=10)
    fig.tight_layout()
    return fig
