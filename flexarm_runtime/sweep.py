"""``flexarm sweep``: a grid or Monte-Carlo sample over plant parameters, run in parallel.

The controller stays designed for the nominal (or a given) arm; each point changes
the simulated plant only.  Points run in chunks, on a local process pool or on a
Dask distributed cluster (the same task function); every worker process loads the
compiled model once (``load_model`` caches per process).  The table is rewritten
atomically as chunks finish, so an interrupted sweep keeps what finished and
``resume=True`` skips the points already in it.
"""
from __future__ import annotations

import ast
import csv
import io
import itertools
import math
import operator
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .params import ArmParams
from .parallel import run_pool

__all__ = ["Vary", "Link", "parse_vary", "parse_link", "make_points", "metric_columns",
           "run_chunk", "run_sweep", "SweepResult", "read_table", "sweep_plots"]

#: INTERFACE.md metrics: per-joint pairs (flattened as NAME_1, NAME_2) and scalars.
PAIR_METRICS = ("thd_m", "u_m", "ue_m", "the_m")
SCALAR_METRICS = ("t_switch", "t_settle", "t_unbounded")


def metric_columns() -> list[str]:
    return (["outcome"] + [f"{m}_{j}" for m in PAIR_METRICS for j in (1, 2)]
            + list(SCALAR_METRICS))


@dataclass(frozen=True)
class Vary:
    """One varied parameter: ``count`` grid values from ``start`` to ``stop`` (inclusive)."""

    name: str
    start: float
    stop: float
    count: int | None = None

    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.count)


def parse_vary(text: str, need_count: bool = True) -> Vary:
    """``NAME=START:STOP:COUNT`` (COUNT may be left out for Monte-Carlo); ValueError if bad."""
    name, sep, rng = str(text).partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"--vary expects NAME=START:STOP:COUNT, got {text!r}")
    if name not in ArmParams.names():
        raise ValueError(f"--vary: unknown parameter {name!r}; allowed: {', '.join(ArmParams.names())}")
    parts = rng.split(":")
    if len(parts) not in (2, 3) or (need_count and len(parts) != 3):
        raise ValueError(f"--vary {name}: expected START:STOP:COUNT, got {rng!r}")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--vary {name}: START and STOP must be numbers, got {rng!r}") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"--vary {name}: START and STOP must be finite, got {rng!r}")
    count = None
    if len(parts) == 3:
        try:
            count = int(parts[2])
        except ValueError:
            raise ValueError(f"--vary {name}: COUNT must be an integer, got {parts[2]!r}") from None
        if count < 1:
            raise ValueError(f"--vary {name}: COUNT must be >= 1, got {count}")
    return Vary(name, start, stop, count)


_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.UAdd: operator.pos, ast.USub: operator.neg}


@dataclass(frozen=True)
class Link:
    """``target = expression`` of other parameters (numbers, names, + - * / **, parentheses)."""

    target: str
    text: str
    tree: ast.Expression = field(compare=False, repr=False)
    names: tuple = ()

    def evaluate(self, values: dict) -> float:
        def ev(node):
            if isinstance(node, ast.Expression):
                return ev(node.body)
            if isinstance(node, ast.Constant):
                return float(node.value)
            if isinstance(node, ast.Name):
                return float(values[node.id])
            if isinstance(node, ast.UnaryOp):
                return _UNOPS[type(node.op)](ev(node.operand))
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        try:
            out = ev(self.tree)
        except (ZeroDivisionError, OverflowError) as exc:
            raise ValueError(f"--link {self.target}={self.text}: {exc}") from None
        if isinstance(out, complex) or not math.isfinite(out):
            raise ValueError(f"--link {self.target}={self.text}: not a finite real number ({out})")
        return out


def _check_node(node, text):
    if isinstance(node, ast.Expression):
        return _check_node(node.body, text)
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ValueError(f"--link: only numbers and parameter names are allowed, got "
                             f"{node.value!r} in {text!r}")
        return set()
    if isinstance(node, ast.Name):
        if node.id not in ArmParams.names():
            raise ValueError(f"--link: unknown parameter {node.id!r} in {text!r}; allowed: "
                             f"{', '.join(ArmParams.names())}")
        return {node.id}
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
        return _check_node(node.operand, text)
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        return _check_node(node.left, text) | _check_node(node.right, text)
    raise ValueError(f"--link: {type(node).__name__} is not allowed in {text!r} (only numbers, "
                     "parameter names, + - * / ** and parentheses)")


def parse_link(text: str) -> Link:
    """Parse ``NAME=EXPR`` safely (``ast``, never ``eval``); ValueError if bad or unsafe."""
    target, sep, expr = str(text).partition("=")
    target = target.strip()
    if not sep or not target or not expr.strip():
        raise ValueError(f"--link expects NAME=EXPRESSION, got {text!r}")
    if target not in ArmParams.names():
        raise ValueError(f"--link: unknown parameter {target!r}; allowed: {', '.join(ArmParams.names())}")
    if len(expr) > 200:
        raise ValueError(f"--link {target}: expression longer than 200 characters")
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except SyntaxError:
        raise ValueError(f"--link {target}: cannot parse expression {expr!r}") from None
    names = _check_node(tree, expr)
    if target in names:
        raise ValueError(f"--link {target}: the expression must not use {target} itself")
    return Link(target, expr.strip(), tree, tuple(sorted(names)))


def make_points(varies, links=(), samples: int | None = None, seed: int = 0,
                base: ArmParams | None = None) -> tuple[list[str], list[dict]]:
    """(parameter columns, points): each point maps varied then linked names to values.

    Grid: the cartesian product of each ``Vary``'s values (first one outermost).
    Monte-Carlo (``samples``): uniform in [start, stop], ``numpy.random.default_rng(seed)``.
    Every point is checked as an :class:`ArmParams`; a non-physical one raises ValueError.
    """
    varies, links = list(varies), list(links)
    if not varies:
        raise ValueError("give at least one --vary NAME=START:STOP:COUNT")
    names = [v.name for v in varies]
    if len(set(names)) != len(names):
        raise ValueError(f"--vary: a parameter is given twice ({', '.join(names)})")
    for ln in links:
        if ln.target in names:
            raise ValueError(f"--link {ln.target}: it is already varied by --vary")
    if len({ln.target for ln in links}) != len(links):
        raise ValueError("--link: a parameter is linked twice")
    base = base or ArmParams.nominal()
    if samples is not None:
        if samples < 1:
            raise ValueError(f"--samples must be >= 1, got {samples}")
        rng = np.random.default_rng(seed)
        draws = rng.uniform([v.start for v in varies], [v.stop for v in varies],
                            size=(samples, len(varies)))
        raw = [dict(zip(names, map(float, row))) for row in draws]
    else:
        for v in varies:
            if v.count is None:
                raise ValueError(f"--vary {v.name}: COUNT is needed for a grid (or give --samples)")
        raw = [dict(zip(names, map(float, combo)))
               for combo in itertools.product(*(v.values() for v in varies))]
    points = []
    for i, point in enumerate(raw):
        values = {**base.as_dict(), **point}
        for ln in links:
            point[ln.target] = values[ln.target] = ln.evaluate(values)
        try:
            base.replace(**point)
        except ValueError as exc:
            raise ValueError(f"point {i} ({_fmt_point(point)}): {exc}") from None
        points.append(point)
    return names + [ln.target for ln in links], points


def _fmt_point(point):
    return ", ".join(f"{k}={v:.6g}" for k, v in point.items())


def _flatten(metrics: dict) -> dict:
    row = {"outcome": metrics["outcome"]}
    for m in PAIR_METRICS:
        for j in (0, 1):
            row[f"{m}_{j + 1}"] = metrics[m][j]
    for m in SCALAR_METRICS:
        row[m] = metrics.get(m)
    return row


def run_chunk(task: tuple) -> list[tuple[int, dict]]:
    """Run one chunk of points in this process: the task function of the pool and of Dask.

    ``task = (case id, n, base plant dict, design dict or None, [(index, point dict)], options)``;
    returns ``[(index, flattened metrics)]``.  Plain data in and out: the compiled model is
    loaded (once per process) here, never sent between processes.
    """
    from .simulate import simulate
    case_id, n, base, design, items, options = task
    base_p = ArmParams(**base)
    design_p = ArmParams(**design) if design is not None else None
    out = []
    for index, point in items:
        res = simulate(case_id, n=n, plant=base_p.replace(**point), design_params=design_p,
                       compare=False, **options)
        out.append((index, _flatten(res.metrics)))
    return out


# --- the table ---------------------------------------------------------------------------

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _table_text(columns, rows: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for index in sorted(rows):
        w.writerow([_cell(rows[index].get(c)) for c in columns])
    return buf.getvalue()


def read_table(path) -> tuple[list[str], list[dict]]:
    """(columns, rows) of a sweep table; numbers as float (point as int), empty cells None."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        columns = next(reader, [])
        rows = []
        for raw in reader:
            if len(raw) != len(columns):
                continue  # a damaged line: the point is run again
            row = {}
            for c, v in zip(columns, raw):
                if c == "outcome":
                    row[c] = v
                elif c == "point":
                    row[c] = int(v)
                else:
                    row[c] = float(v) if v != "" else None
            rows.append(row)
    return columns, rows


@dataclass
class SweepResult:
    case: str
    columns: list
    param_columns: list
    rows: list          # dicts in point order
    path: Path | None
    computed: int
    skipped: int
    total: int
    interrupted: bool
    wall_s: float

    def outcomes(self) -> dict:
        out = {}
        for r in self.rows:
            out[r["outcome"]] = out.get(r["outcome"], 0) + 1
        return out


def _chunks(items, size):
    return [items[i:i + size] for i in range(0, len(items), size)]


def run_sweep(case, varies, links=(), *, samples=None, seed=0, n=2, base=None, design=None,
              out=None, workers=None, scheduler=None, resume=False, progress=None,
              chunk_size=None, options=None, stop_after=None) -> SweepResult:
    """Run the sweep; returns the table (also written to ``out/sweep-<CASE>.csv``).

    ``progress(k)`` is called with the number of points each finished chunk adds.
    ``stop_after`` (tests): behave as on Ctrl-C once that many points finished.
    KeyboardInterrupt stops the workers, writes what finished and returns with
    ``interrupted=True``.
    """
    from .cases import get_case
    from .output import atomic_write
    case = get_case(case) if isinstance(case, str) else case
    t0 = time.perf_counter()
    base = base or ArmParams.nominal().replace(**case.plant)
    param_cols, points = make_points(varies, links, samples, seed, base)
    columns = ["point"] + param_cols + metric_columns()
    path = Path(out) / f"sweep-{case.id}.csv" if out is not None else None
    rows: dict = {}
    if resume and path is not None and path.exists():
        old_cols, old_rows = read_table(path)
        if old_cols != columns:
            raise ValueError(f"--resume: {path} has other columns ({', '.join(old_cols)}); "
                             "remove it or run without --resume")
        for r in old_rows:
            i = r["point"]
            if 0 <= i < len(points) and all(r[c] == points[i][c] for c in param_cols):
                rows[i] = r
    skipped = len(rows)
    todo = [(i, p) for i, p in enumerate(points) if i not in rows]
    workers = workers or os.cpu_count() or 1
    if chunk_size is None:
        chunk_size = max(1, min(50, math.ceil(len(todo) / (4 * workers)) if todo else 1))
    base_d = base.as_dict()
    design_d = design.as_dict() if design is not None else None
    tasks = [(case.id, n, base_d, design_d, chunk, dict(options or {}))
             for chunk in _chunks(todo, chunk_size)]
    done_now = 0
    interrupted = False

    def write():
        if path is not None:
            atomic_write(path, _table_text(columns, rows))

    def collect(batch):
        nonlocal done_now
        for index, metrics in batch:
            rows[index] = {"point": index, **points[index], **metrics}
        done_now += len(batch)
        write()
        if progress is not None:
            progress(len(batch))
        if stop_after is not None and done_now >= stop_after:
            raise KeyboardInterrupt

    write()
    try:
        if not tasks:
            pass
        elif scheduler is not None:
            _run_dask(scheduler, tasks, collect)
        elif workers <= 1:
            for task in tasks:
                collect(run_chunk(task))
        else:
            run_pool(run_chunk, tasks, workers, collect)
    except KeyboardInterrupt:
        interrupted = True
        write()
    ordered = [rows[i] for i in sorted(rows)]
    return SweepResult(case.id, columns, param_cols, ordered, path, done_now, skipped,
                       len(points), interrupted, time.perf_counter() - t0)


def _run_dask(address, tasks, collect):
    from distributed import Client, as_completed
    with Client(address, timeout=30) as client:
        futures = client.map(run_chunk, tasks, pure=False)
        try:
            for _fut, batch in as_completed(futures, with_results=True):
                collect(batch)
        except KeyboardInterrupt:
            client.cancel(futures)
            raise


def sweep_plots(res: SweepResult, varied: list[str], out_dir, grid: bool = True) -> list[Path]:
    """One figure per varied parameter (1 or 3+ varied), or a colour map for two on a grid
    (the figures live in :mod:`flexarm_runtime.robustness`)."""
    from .robustness import sweep_figures
    return sweep_figures(res, varied, out_dir, grid)
