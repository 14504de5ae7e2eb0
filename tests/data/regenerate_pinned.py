"""Rewrite reproduce_pinned.json from the current code (only for changes meant to alter results)."""
import json
from pathlib import Path

from flexarm_runtime.report import extra_jobs, run_jobs
from flexarm_runtime.cases import all_cases


def _strip(summary):
    out = {k: v for k, v in summary.items() if k != "wall_s"}
    if "complete" in out:
        out["complete"] = _strip(out["complete"])
    return out


if __name__ == "__main__":
    jobs = {cid: (cid, {}) for cid in all_cases()}
    jobs.update(extra_jobs())
    pinned = {key: _strip(res.summary()) for key, res in run_jobs(jobs).items()}
    path = Path(__file__).with_name("reproduce_pinned.json")
    path.write_text(json.dumps(pinned, indent=1, sort_keys=True) + "\n")
    print(f"wrote {path}")
