"""Mode-shape bases of the derivation: which admissible functions each link uses.

Kept free of SymPy, CasADi and mpmath imports: the runtime uses it to name
folders and to check a generated model's basis before loading it.

Two bases are available:

``"clamped-free"`` (the default, MODEL.md, the thesis's choice)
    bare cantilever eigenfunctions, the same for both links.
``"loaded"``
    per link, the eigenfunctions of a beam clamped at its joint with a tip mass
    M and a tip rotary inertia J standing for what it carries, lumped as:

    - link 1: ``M = m_h + rho2 L2 + m_p`` (motor, all of link 2, payload) and
      ``J = J_h + rho2 L2^3 / 3 + m_p L2^2 + J_p`` (motor, link 2 and payload
      taken rigid, about joint 2).  The static moment of link 2 and payload
      about joint 2 (which couples tip translation and rotation and depends on
      theta2) is left out, so the basis is the same at every arm pose;
    - link 2: ``M = m_p``, ``J = J_p``.

    The loads are evaluated once, at the arm given to :func:`basis_spec` (the
    nominal arm for ``make derive BASIS=loaded``); a model derived with them
    still takes every parameter as an input: another payload changes the
    equations, not the basis (it stays an admissible, slightly less apt, basis).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

__all__ = ["BASES", "DEFAULT_BASIS", "BasisSpec", "check_basis", "basis_spec", "basis_suffix"]

BASES = ("clamped-free", "loaded")
DEFAULT_BASIS = "clamped-free"


def check_basis(name) -> str:
    """Return ``name`` if it is a known basis, else raise ValueError (one line)."""
    if name not in BASES:
        raise ValueError(f"basis must be one of {', '.join(BASES)}, got {name!r}")
    return name


def basis_suffix(name: str) -> str:
    """Folder and library suffix: ``""`` for the default basis, ``"-loaded"`` otherwise."""
    return "" if check_basis(name) == DEFAULT_BASIS else f"-{name}"


@dataclass(frozen=True)
class BasisSpec:
    """A basis and, per link, its tip load: ``links[i] = (M kg, J kg m^2, rho kg/m, L m)``."""

    name: str
    links: tuple = ((0.0, 0.0, 1.0, 1.0), (0.0, 0.0, 1.0, 1.0))

    def ratios(self, i: int) -> tuple[float, float]:
        """Dimensionless tip mass and inertia of link i (1 or 2): ``(M / (rho L), J / (rho L^3))``."""
        M, J, rho, L = self.links[i - 1]
        return M / (rho * L), J / (rho * L**3)

    def manifest_entry(self) -> dict:
        """What ``manifest.json`` records under ``"basis"`` (JSON round-trips it exactly)."""
        return {"name": self.name,
                "links": [{"tip_mass": M, "tip_inertia": J, "rho": rho, "L": L,
                           "mass_ratio": self.ratios(i + 1)[0],
                           "inertia_ratio": self.ratios(i + 1)[1]}
                          for i, (M, J, rho, L) in enumerate(self.links)]}

    def hash_text(self) -> str:
        """The line the derivation hash adds for this basis (floats by repr: exact)."""
        return f"basis={self.name} links={[tuple(map(repr, l)) for l in self.links]}\n"

    @classmethod
    def from_manifest(cls, entry: dict) -> "BasisSpec":
        links = tuple((float(l["tip_mass"]), float(l["tip_inertia"]), float(l["rho"]),
                       float(l["L"])) for l in entry["links"])
        return cls(check_basis(entry["name"]), links)


def basis_spec(name: str, params: Mapping[str, float] | None = None) -> BasisSpec:
    """The :class:`BasisSpec` of basis ``name`` for the arm ``params`` (MODEL.md names, SI).

    ``params`` is needed for ``"loaded"`` only (the lumping of the module docstring).
    """
    check_basis(name)
    if name == DEFAULT_BASIS:
        return BasisSpec(name)
    if params is None:
        raise ValueError("basis 'loaded' needs the arm's parameters to lump its tip loads")
    p = {k: float(params[k]) for k in ("L1", "L2", "rho1", "rho2", "m_h", "J_h", "m_p", "J_p")}
    L2, rho2 = p["L2"], p["rho2"]
    M1 = p["m_h"] + rho2 * L2 + p["m_p"]
    J1 = p["J_h"] + rho2 * L2**3 / 3 + p["m_p"] * L2**2 + p["J_p"]
    return BasisSpec(name, ((M1, J1, p["rho1"], p["L1"]), (p["m_p"], p["J_p"], rho2, L2)))
