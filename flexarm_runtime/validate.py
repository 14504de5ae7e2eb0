"""Assumed modes beside the finite-element reference: tables and the error plot (issue 8).

The locked-joint frequencies of the assumed-mode model (``sqrt(eig(D22^-1 K_q))``,
:meth:`Model.locked_frequencies`) against :func:`flexarm_runtime.fem.fe_frequencies`
at the same joint angles, for any n and either basis (:mod:`derive.basis`):

- gravity off: both models with g = 0; the assumed-mode static state is then
  q* = 0, ``z = (theta1, theta2, 0, ...)``, and Rayleigh-Ritz applies (the
  assumed modes span a subspace of the continuum's admissible functions, so
  their frequencies bound the exact ones from above);
- gravity on: the FE's geometric stiffness of the static axial forces on the
  undeformed geometry, against the assumed-mode Hessian with gravity at the
  same undeformed state (q = 0).  The assumed-mode V of MODEL.md has no
  foreshortening, so it lacks the links' own axial-force stiffness
  (1/2 int N w'^2): with gravity the two are different models of gravity and
  the Rayleigh-Ritz bound is no longer guaranteed.

Models other than the committed ones are derived once into
``<cache>/generated`` (``$FLEXARM_CACHE_DIR`` or ``~/.cache/flexarm``) and
re-verified on every load like any generated code.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from derive.basis import BASES, DEFAULT_BASIS

from .fem import fe_frequencies
from .params import ArmParams

__all__ = ["assumed_mode_frequencies", "model_for", "validation_table", "format_table",
           "plot_errors"]


def assumed_mode_frequencies(model, theta, p: ArmParams, gravity: bool = False) -> np.ndarray:
    """Assumed-mode locked-joint frequencies at ``theta`` (rad), q = 0, rad/s ascending (2n,).

    ``gravity=False`` evaluates with g = 0 (then q = 0 is the static state);
    ``True`` keeps ``p.g`` (gravity's part of the Hessian at the undeformed state).
    """
    z = np.zeros(model.k)
    z[:2] = np.asarray(theta, dtype=float)
    return model.locked_frequencies(z, p if gravity else p.replace(g=0.0))


def model_for(n: int, basis: str = DEFAULT_BASIS, root: Path | None = None):
    """The compiled model for (n, basis): the committed one if current, else derived once.

    Derived models go to ``root`` (default ``<cache>/generated``).
    """
    from .build import cache_dir
    from .model import StaleModelError, load_model
    try:
        return load_model(n, basis=basis)
    except StaleModelError:
        pass
    root = Path(root or cache_dir() / "generated")
    try:
        return load_model(n, root=root, basis=basis)
    except StaleModelError:
        from derive.codegen import derive_model
        root.mkdir(parents=True, exist_ok=True)
        derive_model(n, root=root, basis=basis)
        return load_model(n, root=root, basis=basis)


def validation_table(ns=range(1, 7), theta_deg=(90, 60), elements: int = 80,
                     gravity: bool = False, p: ArmParams | None = None, modes: int = 4,
                     models: dict | None = None, basis: str = DEFAULT_BASIS) -> list[dict]:
    """Assumed-mode vs FE locked-joint frequencies at ``theta_deg`` for each n in ``ns``.

    Returns one row per n: ``{"n", "basis", "gravity", "theta_deg", "elements", "am": [...],
    "fe": [...], "rel_error": [...]}`` for the first ``min(modes, 2n)`` modes,
    frequencies in rad/s, ``rel_error = am / fe - 1``.  ``models`` may map n to
    already loaded models of this basis; the others come from :func:`model_for`.
    """
    if basis not in BASES:
        raise ValueError(f"basis must be one of {', '.join(BASES)}, got {basis!r}")
    p = p or ArmParams.nominal()
    theta = np.radians(np.asarray(theta_deg, dtype=float))
    fe = fe_frequencies(theta, p, elements, count=modes, gravity=gravity)
    rows = []
    for n in ns:
        n = int(n)
        model = (models or {}).get(n) or model_for(n, basis)
        if model.basis != basis:
            raise ValueError(f"model for n={n} has basis {model.basis!r}, table asked for {basis!r}")
        am = assumed_mode_frequencies(model, theta, p, gravity)[:modes]
        k = am.size
        rows.append({"n": n, "basis": basis, "gravity": bool(gravity),
                     "theta_deg": tuple(float(t) for t in theta_deg),
                     "elements": int(elements), "am": am.tolist(), "fe": fe[:k].tolist(),
                     "rel_error": (am / fe[:k] - 1.0).tolist()})
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of :func:`validation_table` rows (one basis and gravity setting or more)."""
    if not rows:
        return ""
    m = max(len(r["am"]) for r in rows)
    fe = max((r["fe"] for r in rows), key=len)
    head = ("| basis | n | " + " | ".join(f"ω{j + 1} AM (rad/s) | err{j + 1}" for j in range(m))
            + " |")
    sep = "|---|---|" + "---:|---:|" * m
    g = "on (geometric stiffness, q = 0)" if rows[0].get("gravity") else "off (g = 0)"
    lines = [f"Locked joints at θ = {rows[0]['theta_deg']} deg, gravity {g}; FE reference: "
             f"{rows[0]['elements']} frame elements per link.", "", head, sep]
    lines.append("| FE | — | " + " | ".join(f"{fe[j]:.4f} | —" if j < len(fe) else " | "
                                            for j in range(m)) + " |")
    for r in rows:
        cells = []
        for j in range(m):
            if j < len(r["am"]):
                cells.append(f"{r['am'][j]:.4f} | {100 * r['rel_error'][j]:+.2f} %")
            else:
                cells.append("— | —")
        lines.append(f"| {r.get('basis', DEFAULT_BASIS)} | {r['n']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_errors(rows: list[dict], path) -> Path:
    """PNG of |relative error| against n, one line per (basis, mode), log scale; returns path."""
    from .plots import plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    styles = {"clamped-free": "--", "loaded": "-"}
    colors = ["C0", "C1", "C2", "C3", "C4", "C5"]
    for basis in dict.fromkeys(r.get("basis", DEFAULT_BASIS) for r in rows):
        sub = sorted((r for r in rows if r.get("basis", DEFAULT_BASIS) == basis),
                     key=lambda r: r["n"])
        modes = max(len(r["rel_error"]) for r in sub)
        for j in range(modes):
            pts = [(r["n"], abs(r["rel_error"][j])) for r in sub if j < len(r["rel_error"])]
            ax.semilogy([a for a, _ in pts], [max(b, 1e-9) for _, b in pts],
                        styles.get(basis, ":"), marker="o", color=colors[j % len(colors)],
                        label=f"{basis}, mode {j + 1}")
    for level in (0.01, 0.05):
        ax.axhline(level, color="0.6", lw=0.8)
    g = "gravity on" if rows[0].get("gravity") else "gravity off"
    ax.set_xlabel("assumed modes per link n")
    ax.set_ylabel("|ω_AM / ω_FE − 1|")
    ax.set_title(f"Locked-joint frequencies at θ = {rows[0]['theta_deg']} deg vs FE, {g}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
