"""``flexarm reproduce``: every case, ours beside the thesis's figures, as a Markdown table."""
from __future__ import annotations

from pathlib import Path

from .cases import all_cases, thesis_results
from .simulate import SimulationResult, simulate

__all__ = ["FIGURES", "run_cases", "comparison_rows", "markdown_report"]

FIGURES = (("thd_m", "deg/s"), ("u_m", "N m"), ("ue_m", "cm"), ("the_m", "deg"))
SCALARS = (("t_switch", "s"), ("t_settle", "s"))


def run_cases(case_ids=None, n: int = 2, progress=None, on_error=None) -> dict:
    """Simulate each case (default all); returns id -> SimulationResult or Exception."""
    ids = list(case_ids or all_cases())
    results = {}
    for cid in ids:
        if progress is not None:
            progress(cid)
        try:
            results[cid] = simulate(cid, n=n)
        except Exception as exc:  # one failing case must not hide the others
            if on_error is None:
                raise
            on_error(cid, exc)
            results[cid] = exc
    return results


def _fmt(x):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    return f"{x:.4g}"


def _ratio(ours, theirs):
    if ours is None or theirs in (None, 0) or isinstance(theirs, str):
        return "-"
    return f"{ours / theirs:.2f}"


def comparison_rows(cid: str, summary: dict, thesis: dict) -> list[tuple]:
    """(case, figure, joint, ours, thesis, ratio) rows for one case."""
    rows = []
    if thesis.get("outcome") or summary["outcome"] != "ok":
        rows.append((cid, "outcome", "", summary["outcome"], thesis.get("outcome", "ok"), "-"))
    for name, unit in FIGURES:
        theirs = thesis.get(name)
        if theirs is None and name not in summary:
            continue
        for j in range(2):
            t = None if theirs is None else theirs[j]
            rows.append((cid, f"{name} ({unit})", str(j + 1), summary[name][j], t,
                         _ratio(summary[name][j], t)))
    for name, unit in SCALARS:
        if thesis.get(name) is not None or summary.get(name) is not None:
            rows.append((cid, f"{name} ({unit})", "", summary.get(name), thesis.get(name),
                         _ratio(summary.get(name), thesis.get(name))))
    return rows


def markdown_report(results: dict[str, SimulationResult | Exception]) -> str:
    """The reproduce table: every figure, ours beside the thesis's, with the ratio."""
    thesis = thesis_results()["case"]
    lines = ["| case | figure | joint | ours | thesis | ours/thesis |",
             "|---|---|---|---|---|---|"]
    for cid, res in results.items():
        if isinstance(res, Exception):
            lines.append(f"| {cid} | error | | {type(res).__name__}: {res} | | |")
            continue
        summary = res.summary()
        for row in comparison_rows(cid, summary, thesis.get(cid, {})):
            lines.append("| " + " | ".join(_fmt(x) for x in row) + " |")
        if res.complete is not None:
            comp = {**res.complete.summary(), "case": cid}
            for row in comparison_rows(f"{cid} (complete)", comp, thesis[cid].get("complete", {})):
                lines.append("| " + " | ".join(_fmt(x) for x in row) + " |")
    return "\n".join(lines) + "\n"


def write_report(results: dict, out_dir: Path) -> Path:
    from .output import atomic_write
    head = ("# flexarm reproduce: ours beside the thesis\n\n"
            "Units as in thesis_results.toml. `complete` rows: the complete inverse controller "
            "on the chapter-4 case, as the thesis compares them.\n\n")
    return atomic_write(Path(out_dir) / "reproduce.md", head + markdown_report(results))
