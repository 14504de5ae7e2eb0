"""Physical parameters of the arm: named, immutable, validated (MODEL.md names, SI units)."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace as _dc_replace

import numpy as np

__all__ = ["ArmParams", "PARAM_UNITS"]

#: Unit of every parameter (MODEL.md), in field order.
PARAM_UNITS = {"L1": "m", "L2": "m", "rho1": "kg/m", "rho2": "kg/m", "EI1": "N m^2",
               "EI2": "N m^2", "m_h": "kg", "J_h": "kg m^2", "J1": "kg m^2", "m_p": "kg",
               "J_p": "kg m^2", "g": "m/s^2"}

_POSITIVE = ("L1", "L2", "rho1", "rho2", "EI1", "EI2")


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the two-link elastic arm.

    Lengths, mass densities and rigidities must be > 0; masses, inertias and g
    must be >= 0; every value finite.  ``ArmParams.nominal()`` is PARAMETERS.md's
    reconstructed default arm.
    """

    L1: float
    L2: float
    rho1: float
    rho2: float
    EI1: float
    EI2: float
    m_h: float
    J_h: float
    J1: float
    m_p: float
    J_p: float
    g: float

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"parameter {f.name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"parameter {f.name} must be finite, got {value}")
            if f.name in _POSITIVE and value <= 0:
                raise ValueError(f"parameter {f.name} must be > 0 {PARAM_UNITS[f.name]}, got {value}")
            if f.name not in _POSITIVE and value < 0:
                raise ValueError(f"parameter {f.name} must be >= 0 {PARAM_UNITS[f.name]}, got {value}")
            object.__setattr__(self, f.name, value)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Parameter names in the order of every generated function's ``p`` input."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def nominal(cls) -> "ArmParams":
        """The shipped default arm (PARAMETERS.md)."""
        return cls(L1=1.6, L2=0.8, rho1=1.35, rho2=1.2, EI1=5200.0, EI2=530.0, m_h=4.6,
                   J_h=0.46, J1=0.0, m_p=4.0, J_p=1.0, g=9.81)

    @classmethod
    def from_mapping(cls, values: dict, base: "ArmParams | None" = None) -> "ArmParams":
        """``base`` (default nominal) with the entries of ``values`` replaced."""
        return (base or cls.nominal()).replace(**values)

    def replace(self, **changes) -> "ArmParams":
        """A copy with the named parameters changed; unknown names raise ValueError."""
        unknown = sorted(set(changes) - set(self.names()))
        if unknown:
            raise ValueError(f"unknown parameter {unknown[0]!r}; allowed: {', '.join(self.names())}")
        return _dc_replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.names()}

    def as_vector(self) -> np.ndarray:
        """Values as a float array (12,) in :meth:`names` order."""
        return np.array([getattr(self, name) for name in self.names()], dtype=float)
