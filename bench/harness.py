"""Benchmark harness of ``bench/run.py``: the row registry, timing helpers and the report.

A *row* is a function ``row(ctx) -> list[Figure]`` registered with :func:`register`.
Every timed figure is the median of repeated runs and is measured beside a
BASELINE in the same process -- interleaved round by round where possible
(:func:`interleaved`) -- so the ratio ours/baseline stays meaningful on a noisy
machine even when the absolute numbers drift.

Adding a row (e.g. a closed-loop simulation)::

    @register("closed-loop 3B")
    def closed_loop(ctx):
        model = ctx.model(2)
        t = interleaved({"ours": lambda: ..., "base": lambda: ...}, ctx.repeats, ctx.budget)
        return [Figure("case 3B, 10 s simulated", t["ours"], t["base"], "s",
                       baseline_label="...", target=("<=", 2.0))]

Rows run in registration order; ``ctx.quick`` tells a row to shrink its work
(CI runs ``--quick`` and it must stay under 60 s in total).
"""
from __future__ import annotations

import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
import timeit
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

__all__ = ["Figure", "Context", "register", "ROWS", "interleaved", "per_call",
           "run_python", "median", "fit_power", "render_table", "machine_info"]

REPO = Path(__file__).resolve().parent.parent


# --- figures -----------------------------------------------------------------------

@dataclass
class Figure:
    """One line of the results table.

    ``ours`` and ``baseline`` are medians in ``unit``.  ``better`` says which
    direction is an improvement ("lower" for times, "higher" for rates, None
    when the baseline is only a yardstick).  ``target`` is ``(op, value)`` with
    op "<=" or ">=", compared with ``ours`` in ``unit``; None for figures
    reported for information.
    """

    figure: str
    ours: float
    baseline: float | None
    unit: str
    baseline_label: str = ""
    target: tuple[str, float] | None = None
    better: str | None = "lower"
    note: str = ""
    samples: list[float] = field(default_factory=list)

    @property
    def ratio(self) -> float | None:
        if self.baseline in (None, 0) or self.ours is None:
            return None
        return self.ours / self.baseline

    @property
    def met(self) -> bool | None:
        if self.target is None or self.ours is None:
            return None
        op, value = self.target
        return self.ours <= value if op == "<=" else self.ours >= value


def _fmt(x: float | None, unit: str) -> str:
    if x is None:
        return "--"
    if unit == "chars":
        return f"{x / 1e3:,.0f} k chars" if x >= 1e4 else f"{x:,.0f} chars"
    if unit == "states/s":
        if x < 1e3:
            return f"{x:.3g} states/s"
        e = int(math.floor(math.log10(x)))
        return f"{x / 10 ** e:.2f}e{e} states/s"
    if unit == "us":
        return f"{x:.3g} us" if x < 1e3 else f"{x:,.0f} us"
    if unit == "s":
        return f"{x:.3g} s" if x < 100 else f"{x:.0f} s"
    return f"{x:.4g} {unit}"


def _fmt_ratio(f: Figure) -> str:
    r = f.ratio
    if r is None:
        return "--"
    text = f"{r:.3g}"
    if f.better == "lower" and r > 0:
        text += f" ({1 / r:.3g}x faster)" if r < 1 else f" ({r:.3g}x slower)"
    elif f.better == "higher" and r > 0:
        text += f" ({r:.3g}x faster)" if r >= 1 else f" ({1 / r:.3g}x slower)"
    return text


def _fmt_target(f: Figure) -> str:
    if f.target is None:
        return "(info)"
    op, value = f.target
    return f"{op} {_fmt(value, f.unit)}"


def render_table(figures: list[Figure]) -> str:
    """The results as one Markdown table."""
    lines = ["| figure | ours | baseline | ratio | target | met? |",
             "|---|---|---|---|---|---|"]
    for f in figures:
        base = _fmt(f.baseline, f.unit)
        if f.baseline_label:
            base += f" ({f.baseline_label})"
        met = {True: "yes", False: "**NO**", None: "--"}[f.met]
        name = f.figure + (f" [{f.note}]" if f.note else "")
        lines.append(f"| {name} | {_fmt(f.ours, f.unit)} | {base} | {_fmt_ratio(f)} | "
                     f"{_fmt_target(f)} | {met} |")
    return "\n".join(lines)


# --- context and registry ----------------------------------------------------------

@dataclass
class Context:
    """What every row gets: the run mode, a scratch folder and shared state."""

    quick: bool
    tmp: Path
    repeats: int            # default repeats of a timed figure (median over these)
    budget: float           # seconds one timed sample should take (timeit number is set from it)
    notes: list[str] = field(default_factory=list)      # free text for RESULTS.md
    sections: dict[str, str] = field(default_factory=dict)  # extra Markdown sections by title
    shared: dict = field(default_factory=dict)           # state rows pass on to later rows

    def log(self, msg: str) -> None:
        print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    def model(self, n: int = 2):
        """The compiled model for n: the committed ``generated/n<N>`` if it is current,
        otherwise a fresh ``python -m derive`` into the scratch folder (noted in RESULTS.md)."""
        key = ("model", n)
        if key in self.shared:
            return self.shared[key]
        from flexarm_runtime.model import StaleModelError, load_model
        try:
            m = load_model(n)
            source = f"generated/n{n} (committed)"
        except StaleModelError as exc:
            root = self.tmp / "derived"
            if not (root / f"n{n}" / "manifest.json").exists():
                self.log(f"generated/n{n} is stale ({exc}); deriving n={n} into {root}")
                run_python(["-m", "derive", "--n", str(n), "--out", str(root)])
            m = load_model(n, root)
            source = f"fresh derivation in a scratch folder (generated/n{n} was stale: {exc})"
        self.notes.append(f"Model n={n} benchmarked from {source}; library {m.library_path}.")
        self.shared[key] = m
        return m


Row = Callable[[Context], list[Figure]]
ROWS: list[tuple[str, Row]] = []


def register(name: str):
    """Decorator: append ``row(ctx) -> list[Figure]`` to :data:`ROWS` under ``name``."""
    def deco(fn: Row) -> Row:
        ROWS.append((name, fn))
        return fn
    return deco


# --- timing ------------------------------------------------------------------------

def median(xs):
    return statistics.median(xs) if xs else None


def per_call(fn: Callable[[], object], budget: float) -> int:
    """A timeit ``number`` so that one sample of ``fn`` takes about ``budget`` seconds."""
    number, elapsed = 1, 0.0
    while True:
        elapsed = timeit.Timer(fn).timeit(number)
        if elapsed >= budget / 5 or number >= 10**7:
            break
        number *= 10 if elapsed < budget / 50 else 2
    return max(1, int(number * budget / max(elapsed, 1e-9)))


def interleaved(candidates: dict[str, Callable[[], object]], repeats: int, budget: float,
                numbers: dict[str, int] | None = None) -> dict[str, list[float]]:
    """Seconds per call of each candidate, ``repeats`` samples each, taken round-robin.

    Interleaving puts every candidate under the same machine conditions in each
    round, so their ratio is robust against drift.  ``numbers`` fixes timeit's
    loop count per candidate (default: calibrated to ``budget``).
    """
    numbers = dict(numbers or {})
    for name, fn in candidates.items():
        fn()  # warm up (first-call costs: lazy init, page faults)
        numbers.setdefault(name, per_call(fn, budget))
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            samples[name].append(timeit.Timer(fn).timeit(numbers[name]) / numbers[name])
    return samples


def run_python(args: list[str], cwd: Path = REPO, timeout: float = 900) -> tuple[str, float]:
    """Run the project's interpreter in a fresh process; return (stdout, wall seconds)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc.stdout, wall


def fit_power(ns, ys) -> tuple[float, float, float]:
    """Least squares of log y = log c + a log n; returns (a, c, r^2)."""
    lx = [math.log(n) for n in ns]
    ly = [math.log(y) for y in ys]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    sxx = sum((x - mx) ** 2 for x in lx)
    sxy = sum((x - mx) * (y - my) for x, y in zip(lx, ly))
    a = sxy / sxx
    c = math.exp(my - a * mx)
    ss_res = sum((y - (my + a * (x - mx))) ** 2 for x, y in zip(lx, ly))
    ss_tot = sum((y - my) ** 2 for y in ly)
    return a, c, 1 - ss_res / ss_tot if ss_tot > 0 else 1.0


def machine_info() -> dict[str, str]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {"nproc": str(os.cpu_count()), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform()}
    try:
        cc = shlex.split(os.environ.get("CC", "cc"))
        info["cc"] = subprocess.run([*cc, "--version"], capture_output=True,
                                    text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        info["cc"] = "unknown"
    for mod in ("numpy", "sympy", "casadi"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = "missing"
    return info
