"""The compiled arm model: ``load_model(n, basis=...)`` and the :class:`Model` it returns.

``load_model`` checks the generated code under ``generated/n<N>/`` (or
``generated/n<N>-loaded/`` for the load-aware basis) against its
manifest and against the current derivation sources before anything is
compiled or loaded; a mismatch raises :class:`StaleModelError` saying what to
run.  Numeric calls go straight to the compiled C (see :mod:`.compiled`); the
same functions are available as CasADi SX functions for composing closed loops.
"""
from __future__ import annotations

import fcntl
import json
from contextlib import contextmanager
from functools import cached_property
from pathlib import Path

import numpy as np

from derive.basis import BASES, DEFAULT_BASIS, BasisSpec, basis_spec, basis_suffix
from derive.fingerprint import DERIVE_DIR, GENERATED_DIR, derivation_hash, file_hash, model_dir

from .build import compile_library
from .compiled import CompiledLibrary
from .params import ArmParams

__all__ = ["Model", "StaleModelError", "load_model"]

_REQUIRED = ("mass_matrix", "h", "grad_V", "hess_V", "tip_deflection", "energy",
             "dynamics_terms", "forward_dynamics", "inversion_terms",
             "linearize_inverse", "linearize_plant")


class StaleModelError(RuntimeError):
    """Generated code is missing, edited, truncated or made by another derivation."""


@contextmanager
def _shared_lock(root: Path, n: int, basis: str = DEFAULT_BASIS):
    """Hold derive's lock shared while reading, so a concurrent derive's swap is not seen half-done."""
    try:
        fh = open(root / f".n{n}{basis_suffix(basis)}.lock", "a")
    except OSError:  # read-only checkout: nobody can be deriving into it
        yield
        return
    with fh:
        fcntl.flock(fh, fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _expected_basis(basis: str) -> BasisSpec:
    """The basis spec load_model expects: the loaded basis is lumped at the nominal arm."""
    return basis_spec(basis, ArmParams.nominal().as_dict() if basis != DEFAULT_BASIS else None)


def _basis_problem(manifest: dict, expected: BasisSpec) -> str | None:
    """Why the manifest's basis is not ``expected`` (None if it is)."""
    entry = manifest.get("basis")
    found = DEFAULT_BASIS if entry is None else entry.get("name")
    if found != expected.name:
        return f"basis mismatch: the code is for basis {found!r}, {expected.name!r} was asked for"
    if entry is not None and BasisSpec.from_manifest(entry) != expected:
        return ("basis loads differ from the nominal arm's lumped tip loads "
                f"({entry['links']} vs {expected.manifest_entry()['links']})")
    return None


def _check(n: int, root: Path, basis: str = DEFAULT_BASIS) -> tuple[dict, Path, str]:
    """Verify the generated files for n and basis; return (manifest, C path, serialised functions)."""
    extra = "" if basis == DEFAULT_BASIS else f" BASIS={basis}"
    remake = (f"run `make derive N={n}{extra}` (or `flexarm derive --n {n}"
              + ("" if basis == DEFAULT_BASIS else f" --basis {basis}") + "`)")
    expected = _expected_basis(basis)
    folder = model_dir(n, root, basis)
    manifest_path = folder / "manifest.json"
    if not manifest_path.exists():
        raise StaleModelError(f"no generated model for n={n} in {folder}: {remake}")
    try:
        manifest = json.loads(manifest_path.read_text())
        lib = manifest["library"]
        c_path = folder / f"{lib}.c"
        problems = []
        if manifest.get("n") != n:
            problems.append(f"manifest is for n={manifest.get('n')}")
        if tuple(manifest["param_names"]) != ArmParams.names():
            problems.append("parameter order differs from ArmParams")
        missing = [f for f in _REQUIRED if f not in manifest["functions"]]
        if missing:
            problems.append(f"functions missing: {', '.join(missing)}")
        mismatch = _basis_problem(manifest, expected)
        if mismatch:
            problems.append(mismatch)
        if manifest["derivation_sha256"] != derivation_hash(n, expected):
            problems.append("derive/ sources changed since this code was generated")
        if not c_path.exists() or file_hash(c_path) != manifest["c_sha256"]:
            problems.append(f"{c_path.name} does not match its manifest hash")
        serial_path = folder / "functions.json"
        if not serial_path.exists() or file_hash(serial_path) != manifest["functions_sha256"]:
            problems.append("functions.json does not match its manifest hash")
    except (KeyError, TypeError, ValueError) as exc:
        raise StaleModelError(f"unreadable manifest {manifest_path} ({exc}): {remake}") from None
    if problems:
        raise StaleModelError(f"generated model n={n} basis={basis} refused "
                              f"({'; '.join(problems)}): {remake}")
    return manifest, c_path, serial_path.read_text()


def _vector(name: str, x, size: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.shape[0] != size:
        raise ValueError(f"{name} must be a 1-D array of length {size}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def _params(p) -> np.ndarray:
    if not isinstance(p, ArmParams):
        raise TypeError(f"p must be an ArmParams, got {type(p).__name__}")
    return p.as_vector()


class Model:
    """Compiled equations of motion ``D(z) zdd + h(z, zd) + dV/dz = B1 u`` for n modes per link.

    All methods take ``z``, ``zd`` as 1-D arrays of length k = 2 + 2n (MODEL.md
    order) and ``p`` as :class:`ArmParams`; angles in rad, SI units throughout.
    """

    def __init__(self, manifest: dict, library: CompiledLibrary, serialised: str):
        self.n = int(manifest["n"])
        self.k = 2 + 2 * self.n
        #: Mode-shape basis of the derivation: "clamped-free" or "loaded".
        self.basis = manifest.get("basis", {}).get("name", DEFAULT_BASIS)
        self.manifest = manifest
        self._lib = library
        self._serialised = serialised

    def __repr__(self):
        return (f"<flexarm Model n={self.n} k={self.k} basis={self.basis} "
                f"library={self._lib.path.name}>")

    @property
    def library_path(self) -> Path:
        return self._lib.path

    def compiled(self, name: str):
        """The :class:`~flexarm_runtime.compiled.CompiledFunction` ``name`` (for hot loops)."""
        return self._lib[name]

    @cached_property
    def _sx(self) -> dict:
        import casadi as ca
        return {name: ca.Function.deserialize(s) for name, s in json.loads(self._serialised).items()}

    def casadi_function(self, name: str):
        """The same function as a CasADi SX ``Function`` (for building closed loops)."""
        return self._sx[name]

    # --- the INTERFACE.md surface -------------------------------------------------
    def mass_matrix(self, z, p) -> np.ndarray:
        """D(z), ndarray (k, k), kg m^2 (mixed units for modal rows)."""
        return self._lib["mass_matrix"](_vector("z", z, self.k), _params(p))[0]

    def h(self, z, zd, p) -> np.ndarray:
        """Coriolis and centrifugal terms Ddot zd - dK/dz, ndarray (k,)."""
        return self._lib["h"](_vector("z", z, self.k), _vector("zd", zd, self.k), _params(p))[0][:, 0]

    def grad_V(self, z, p) -> np.ndarray:
        """dV/dz, ndarray (k,)."""
        return self._lib["grad_V"](_vector("z", z, self.k), _params(p))[0][:, 0]

    def hess_V(self, z, p) -> np.ndarray:
        """d2V/dz2, ndarray (k, k)."""
        return self._lib["hess_V"](_vector("z", z, self.k), _params(p))[0]

    def tip_deflection(self, z, p) -> np.ndarray:
        """(w1(L1), w2(L2)) in each link's own frame, m, ndarray (2,)."""
        return self._lib["tip_deflection"](_vector("z", z, self.k), _params(p))[0][:, 0]

    # --- further terms ---------------------------------------------------------------
    def energy(self, z, zd, p) -> tuple[float, float]:
        """(K, V) in J."""
        K, V = self._lib["energy"](_vector("z", z, self.k), _vector("zd", zd, self.k), _params(p))
        return float(K[0, 0]), float(V[0, 0])

    def forward_dynamics(self, z, zd, u, p) -> np.ndarray:
        """zdd solving D zdd = B1 u - h - dV/dz (Cholesky inside the C), ndarray (k,)."""
        return self._lib["forward_dynamics"](_vector("z", z, self.k), _vector("zd", zd, self.k),
                                             _vector("u", u, 2), _params(p))[0][:, 0]

    def equilibrium(self, theta_star, p, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        """Static equilibrium at joint angles ``theta_star`` (rad).

        Solves dV/dq = 0 for q* by Newton's method (3.14); returns
        ``(z_star (k,), u_star (2,))`` with u* = dV/dtheta (5.19), N m.
        """
        z = np.zeros(self.k)
        z[:2] = _vector("theta_star", theta_star, 2)
        for _ in range(50):
            g = self.grad_V(z, p)
            step = np.linalg.solve(self.hess_V(z, p)[2:, 2:], g[2:])
            z[2:] -= step
            if np.max(np.abs(step)) < tol:
                break
        else:
            raise RuntimeError("static equilibrium did not converge in 50 Newton steps")
        return z, self.grad_V(z, p)[:2]

    def locked_frequencies(self, z, p) -> np.ndarray:
        """Locked-joint elastic frequencies sqrt(eig(D22^-1 K_q)) at z, rad/s, ascending (2n,)."""
        from scipy.linalg import eigh
        D, H = self.mass_matrix(z, p), self.hess_V(z, p)
        return np.sqrt(eigh(H[2:, 2:], D[2:, 2:], eigvals_only=True))

    def linearize_inverse(self, z_star, p, G0, G1, G2) -> tuple[np.ndarray, np.ndarray]:
        """(A_tilde (2k+2, 2k+2), B_tilde (2k+2, 2)) of (3.23); gains are the diagonals (2,)."""
        A, B = self._lib["linearize_inverse"](_vector("z_star", z_star, self.k), _params(p),
                                              _vector("G0", G0, 2), _vector("G1", G1, 2),
                                              _vector("G2", G2, 2))
        return A, B

    def linearize_plant(self, z_star, p) -> tuple[np.ndarray, np.ndarray]:
        """(A (2k+2, 2k+2), B (2k+2, 2)) of (5.22): plant at z* with servo-compensator."""
        A, B = self._lib["linearize_plant"](_vector("z_star", z_star, self.k), _params(p))
        return A, B

    def linearize(self, kind: str, p, theta_star=(np.pi / 2, np.pi / 3), gains=None):
        """``control.StateSpace`` of (3.23) (``kind="inverse"``) or (5.22) (``"plant"``) at the
        equilibrium of ``theta_star`` (rad); see :mod:`flexarm_runtime.linearize`."""
        from .linearize import linearize
        return linearize(self, kind, p, theta_star, gains)


_CACHE: dict = {}


def _stamp(n: int, root: Path, basis: str = DEFAULT_BASIS) -> tuple:
    """(size, mtime_ns) of every file the check reads: generated files and derive/ sources."""
    folder = model_dir(n, root, basis)
    paths = [folder / "manifest.json", folder / "functions.json",
             *sorted(folder.glob("*.c")), *sorted(DERIVE_DIR.glob("*.py"))]
    out = []
    for path in paths:
        try:
            st = path.stat()
            out.append((str(path), st.st_size, st.st_mtime_ns))
        except OSError:
            out.append((str(path), None, None))
    return tuple(out)


def load_model(n: int = 2, root: Path | None = None, basis: str = DEFAULT_BASIS) -> Model:
    """Load the compiled model with ``n`` modes per link from ``generated/n<N>[-<basis>]``.

    Parameters
    ----------
    n : int
        Modes per link.
    root : Path, optional
        Root of the generated folders (default the repository's ``generated/``).
    basis : {"clamped-free", "loaded"}
        Mode-shape basis (:mod:`derive.basis`): the thesis's clamped-free modes
        (default, ``generated/n<N>``) or the tip-loaded modes lumped at the
        nominal arm (``generated/n<N>-loaded``).

    Compiles the generated C on first use (cached by content hash under
    ``~/.cache/flexarm``).  Raises ValueError for a bad n or basis and
    :class:`StaleModelError` for missing or non-matching generated code
    (including code made for another basis or other tip loads).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1 (modes per link), got {n!r}")
    if basis not in BASES:
        raise ValueError(f"basis must be one of {', '.join(BASES)}, got {basis!r}")
    n = int(n)
    root = Path(root or GENERATED_DIR)
    key = (str(root.resolve()), n, basis)
    # Every call re-verifies, but hashing (~3 ms) only happens when a file the check
    # reads changed size or mtime since the last verification.
    stamp = _stamp(n, root, basis)
    cached = _CACHE.get(key)
    if cached is None or cached[0] != stamp:
        with _shared_lock(root, n, basis):
            manifest, c_path, serialised = _check(n, root, basis)
            so = compile_library(c_path, manifest["c_sha256"], manifest["library"])
            model = cached[1] if cached is not None and \
                cached[1].manifest["c_sha256"] == manifest["c_sha256"] else \
                Model(manifest, CompiledLibrary(so, manifest["functions"]), serialised)
            _CACHE[key] = (_stamp(n, root, basis), model)
    return _CACHE[key][1]
