"""The figures of `flexarm reproduce` are pinned: a speed-up must not change them.

tests/data/reproduce_pinned.json holds every case's and every extra run's
metrics (9 significant digits).  Captured runs must agree to 1e-6 relative
(absolute floor 1e-9 in the figure's units, for the ~1e-13 deg tracking error
of 3A).  For runs that diverge the figures are measured at the blow-up, where
they amplify round-off; there outcome and t_unbounded must match exactly and
the figures to 1e-3.  Regenerate the file only for a change meant to alter
results, and say so in the commit.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from flexarm_runtime.report import EXTRA_RUNS
from flexarm_runtime.simulate import simulate

PINNED = json.loads((Path(__file__).parent / "data" / "reproduce_pinned.json").read_text())
FIGURES = ("thd_m", "u_m", "ue_m", "the_m", "t_switch", "t_settle")
EXTRA_OPTIONS = {f"{cid}/{label}": (cid, options) for cid, options, label in EXTRA_RUNS}


def _compare(got: dict, want: dict, where: str):
    assert got["outcome"] == want["outcome"], where
    rtol = 1e-6 if want["outcome"] == "ok" else 1e-3
    if want["outcome"] != "ok":
        assert got["t_unbounded"] == want["t_unbounded"], where
    for name in FIGURES:
        g, w = got[name], want[name]
        if w is None:
            assert g is None, f"{where} {name}: got {g}, pinned None"
            continue
        np.testing.assert_allclose(g, w, rtol=rtol, atol=1e-9, err_msg=f"{where} {name}")


@pytest.mark.slow
@pytest.mark.parametrize("key", sorted(PINNED))
def test_figures_match_pinned(key):
    cid, options = EXTRA_OPTIONS.get(key, (key, {}))
    result = simulate(cid, **options)
    got = result.summary()
    _compare(got, PINNED[key], key)
    if "complete" in PINNED[key]:
        _compare(got["complete"], PINNED[key]["complete"], f"{key} complete")
