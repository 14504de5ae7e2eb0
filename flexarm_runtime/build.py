"""Compile generated C into a shared library, cached by content hash.

The library's file name carries the C file's sha256, so a changed source can
never be confused with a library already loaded.  Compilation writes to a
temporary name and renames it into place, so two processes doing the first
build at once both end with a complete library.
"""
from __future__ import annotations

import os
import shlex
import subprocess
import tempfile
from pathlib import Path

__all__ = ["BuildError", "cache_dir", "compile_library"]

#: Compiler flags.  -O1 runs as fast as -O2/-O3 on this code (bit-identical results)
#: and compiles in half the time (bench/RESULTS.md).
CFLAGS = ("-O1", "-fPIC", "-shared")


class BuildError(RuntimeError):
    """The C compiler failed; the message carries its diagnostics."""


def cache_dir() -> Path:
    """``$FLEXARM_CACHE_DIR`` or ``~/.cache/flexarm``."""
    return Path(os.environ.get("FLEXARM_CACHE_DIR") or Path.home() / ".cache" / "flexarm")


def compile_library(source: Path, digest: str, stem: str) -> Path:
    """Compile ``source`` (whose sha256 is ``digest``) to ``<cache>/<stem>_<digest16>.so``.

    Returns the cached library if it exists already.  Raises :class:`BuildError`
    with the compiler's output if compilation fails.
    """
    out_dir = cache_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{stem}_{digest[:16]}.so"
    if target.exists():
        return target
    cc = shlex.split(os.environ.get("CC", "cc"))
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}-", suffix=".so", dir=out_dir)
    os.close(fd)
    cmd = [*cc, *CFLAGS, "-o", tmp, str(source), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        os.unlink(tmp)
        raise BuildError(f"C compiler {cc[0]!r} not found; install gcc or set CC") from None
    if proc.returncode != 0:
        os.unlink(tmp)
        raise BuildError(f"compiling {source} failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
    os.replace(tmp, target)
    return target
