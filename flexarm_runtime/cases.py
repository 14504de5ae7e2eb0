"""The thesis's cases, defined once as data (``data/cases.toml``) and looked up by id."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

__all__ = ["Case", "all_cases", "get_case", "thesis_results", "CONTROLLERS", "STABILISERS"]

CONTROLLERS = ("inverse", "simplified", "adaptive", "none")
STABILISERS = ("off", "switched", "timed")
_FIELDS = {"title", "controller", "stabiliser", "command_poles", "elastic_shift",
           "elastic_poles", "plant", "compare_with", "t_end", "switch_time"}


@dataclass(frozen=True)
class Case:
    """One simulated case.  ``chapter`` is the first digit of the id."""

    id: str
    title: str
    controller: str
    stabiliser: str
    command_poles: tuple = (-2.0, -2 + 2j, -2 - 2j)
    elastic_shift: float = 2.0
    elastic_poles: tuple | None = None
    plant: dict = field(default_factory=dict)
    compare_with: str | None = None
    t_end: float = 10.0
    switch_time: float | None = None

    @property
    def chapter(self) -> int:
        return int(self.id[0])

    def with_controller(self, controller: str) -> "Case":
        """The same case run with another controller (chapter 4's comparison)."""
        return Case(**{**self.__dict__, "controller": controller, "compare_with": None})


def _case(cid: str, raw: dict) -> Case:
    unknown = set(raw) - _FIELDS
    if unknown:
        raise ValueError(f"case {cid}: unknown field {sorted(unknown)[0]!r}")
    if raw.get("controller") not in CONTROLLERS:
        raise ValueError(f"case {cid}: controller must be one of {CONTROLLERS}")
    if raw.get("stabiliser") not in STABILISERS:
        raise ValueError(f"case {cid}: stabiliser must be one of {STABILISERS}")
    kw = dict(raw)
    for key in ("command_poles", "elastic_poles"):
        if key in kw:
            kw[key] = tuple(complex(x) if "j" in str(x) else float(x) for x in kw[key])
    return Case(id=cid, **kw)


@lru_cache(maxsize=None)
def all_cases() -> dict[str, Case]:
    raw = tomllib.loads(resources.files("flexarm_runtime").joinpath("data/cases.toml").read_text())
    return {cid: _case(cid, spec) for cid, spec in raw.items()}


def get_case(case_id: str) -> Case:
    cases = all_cases()
    key = str(case_id).upper()
    if key not in cases:
        raise ValueError(f"unknown case {case_id!r}; allowed: {', '.join(cases)}")
    return cases[key]


@lru_cache(maxsize=None)
def thesis_results() -> dict:
    """The thesis's reported figures per case (a copy of shared/spec/thesis_results.toml)."""
    text = resources.files("flexarm_runtime").joinpath("data/thesis_results.toml").read_text()
    return tomllib.loads(text)
