"""``flexarm reproduce``: every case, ours beside the thesis's figures, as a Markdown table."""
from __future__ import annotations

from pathlib import Path

from .cases import all_cases, get_case, thesis_results
from .simulate import SimulationResult, simulate

__all__ = ["FIGURES", "EXTRA_RUNS", "run_jobs", "run_cases", "run_extras", "extra_jobs",
           "comparison_rows",
           "markdown_report", "write_report"]

#: Runs beyond the thesis's table (case, simulate() options, label): MODEL.md's other
#: reading of the payload cases, and chapter 5 with the LQR fallback stabiliser.
EXTRA_RUNS = (("3C", {"inversion_model": "nominal"}, "nominal-inversion"),
              ("3D", {"inversion_model": "nominal"}, "nominal-inversion"),
              ("5A", {"stabiliser_opts": (2.0, 2.0, "lqr")}, "lqr-stabiliser"),
              ("5B", {"stabiliser_opts": (2.0, 2.0, "lqr")}, "lqr-stabiliser"),
              ("5C", {"stabiliser_opts": (2.0, 2.0, "lqr")}, "lqr-stabiliser"))

FIGURES = (("thd_m", "deg/s"), ("u_m", "N m"), ("ue_m", "cm"), ("the_m", "deg"))
SCALARS = (("t_switch", "s"), ("t_settle", "s"))


def _run_group(group):
    """Run a case's jobs in one process, so runs of one case share its adaptive phase."""
    out = []
    for key, (cid, options) in group:
        try:
            out.append((key, simulate(cid, **options), None))
        except Exception as exc:  # reported per job by run_jobs
            out.append((key, None, exc))
    return out


def run_jobs(jobs: dict, workers: int = 1, progress=None, on_error=None) -> dict:
    """Run ``{key: (case id, simulate options)}``; key -> SimulationResult or Exception.

    ``workers > 1`` runs them in a process pool, one task per case id (adaptive
    cases first, they take longest); results come back in the order of ``jobs``.
    A failing job is passed to ``on_error`` (or raised if it is None) and the
    others still run.
    """
    groups: dict = {}
    for key, job in jobs.items():
        groups.setdefault(job[0], []).append((key, job))
    order = sorted(groups, key=lambda cid: get_case(cid).controller != "adaptive")
    results = {}

    def collect(batch):
        for key, value, error in batch:
            if error is not None:
                if on_error is None:
                    raise error
                on_error(key, error)
                value = error
            results[key] = value
            if progress is not None:
                progress(key)

    if workers <= 1:
        for cid in groups:
            collect(_run_group(groups[cid]))
    else:
        from .parallel import run_pool
        run_pool(_run_group, [groups[cid] for cid in order], workers, collect)
    return {key: results[key] for key in jobs}


def run_cases(case_ids=None, n: int = 2, progress=None, on_error=None, workers: int = 1) -> dict:
    """Simulate each case (default all); returns id -> SimulationResult or Exception."""
    ids = list(case_ids or all_cases())
    return run_jobs({cid: (cid, {"n": n}) for cid in ids}, workers, progress, on_error)


def extra_jobs() -> dict:
    """The :data:`EXTRA_RUNS` as jobs for :func:`run_jobs`, keyed "<id>/<label>"."""
    return {f"{cid}/{label}": (cid, dict(options)) for cid, options, label in EXTRA_RUNS}


def run_extras(progress=None, workers: int = 1) -> dict:
    """Run the :data:`EXTRA_RUNS`."""
    return run_jobs(extra_jobs(), workers, progress)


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


def extras_report(extras: dict) -> str:
    """Rows for the extra runs, beside the thesis's figures of the same case."""
    thesis = thesis_results()["case"]
    lines = ["| run | figure | joint | ours | thesis | ours/thesis |", "|---|---|---|---|---|---|"]
    for key, res in extras.items():
        cid = key.split("/")[0]
        for row in comparison_rows(key, res.summary(), {**thesis.get(cid, {}), "outcome": "ok"}):
            lines.append("| " + " | ".join(_fmt(x) for x in row) + " |")
    return "\n".join(lines) + "\n"


def write_report(results: dict, out_dir: Path, extras: dict | None = None) -> Path:
    """reproduce.md, plus overlay figures: chapter 4 (simplified vs complete), extras vs plant reading."""
    from .output import atomic_write, save_figure
    from .plots import comparison_figure
    out_dir = Path(out_dir)
    head = ("# flexarm reproduce: ours beside the thesis\n\n"
            "Units as in thesis_results.toml. `complete` rows: the complete inverse controller "
            "on the chapter-4 case, as the thesis compares them.\n\n")
    body = head + markdown_report(results)
    for cid, res in results.items():
        if not isinstance(res, Exception) and res.complete is not None:
            save_figure(comparison_figure(res, res.complete, "simplified", "complete"),
                        out_dir / f"{cid}-simplified-vs-complete.png")
    if extras:
        body += ("\n## Further runs\n\n"
                 "`nominal-inversion`: MODEL.md's other reading of the payload cases, the "
                 "inversion carrying m_p = 4 kg while the plant carries the case's payload.  "
                 "`lqr-stabiliser`: chapter 5 with the LQR fallback (Q = I, R = 1e-4 I) in "
                 "place of the pole-shift stabiliser.\n\n" + extras_report(extras))
        for key, res in extras.items():
            cid, label = key.split("/")
            default_run = results.get(cid)
            if default_run is not None and not isinstance(default_run, Exception):
                save_figure(comparison_figure(res, default_run, label, "default"),
                            out_dir / f"{cid}-{label}-vs-default.png")
    return atomic_write(out_dir / "reproduce.md", body)
