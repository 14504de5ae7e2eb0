"""Content hashes that tie generated code to the derivation that made it.

Kept free of SymPy and CasADi imports: the runtime uses it to check, before
loading any generated code, that the code matches the derivation sources.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from .basis import DEFAULT_BASIS, basis_suffix

__all__ = ["DERIVE_DIR", "GENERATED_DIR", "derivation_hash", "file_hash", "model_dir"]

DERIVE_DIR = Path(__file__).resolve().parent
GENERATED_DIR = DERIVE_DIR.parent / "generated"


def file_hash(path: Path) -> str:
    """sha256 of a file's bytes, hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def derivation_hash(n: int, basis=None) -> str:
    """sha256 over every source file of :mod:`derive` (sorted by name), ``n`` and the basis.

    Any edit to the derivation changes it, so generated code made before the
    edit is recognised as stale.  ``basis`` is a :class:`derive.basis.BasisSpec`;
    ``None`` or the default clamped-free basis adds nothing (so the default's
    hash depends on the sources and n only); another basis adds its name and
    its tip loads.
    """
    h = hashlib.sha256(f"flexarm-derivation n={int(n)}\n".encode())
    if basis is not None and basis.name != DEFAULT_BASIS:
        h.update(basis.hash_text().encode())
    for path in sorted(DERIVE_DIR.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def model_dir(n: int, root: Path | None = None, basis: str = DEFAULT_BASIS) -> Path:
    """Folder of the generated code for n modes per link: ``generated/n<N>[-<basis>]``.

    The default clamped-free basis is ``n<N>``; the loaded basis ``n<N>-loaded``.
    """
    return Path(root or GENERATED_DIR) / f"n{int(n)}{basis_suffix(basis)}"
