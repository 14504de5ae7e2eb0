"""Call CasADi-generated C functions through ctypes, without CasADi's per-call overhead.

Each :class:`CompiledFunction` owns preallocated input, output and work buffers
and a prebuilt argument list, so a call is a copy in, one foreign call and a
copy out.  Buffers are per object: one object must not be called from two
threads at once (use processes for parallel work).
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

__all__ = ["CompiledFunction", "CompiledLibrary"]

_INT = ctypes.c_longlong  # casadi_int of the generated code


class CompiledFunction:
    """One generated function ``name(arg, res, iw, w, mem)`` of a loaded library.

    Parameters
    ----------
    lib : ctypes.CDLL
    name : str
    inputs, outputs : list of (name, rows, cols)
        Dense shapes from the manifest.
    """

    def __init__(self, lib: ctypes.CDLL, name: str, inputs, outputs):
        self.name = name
        self.inputs = [tuple(x) for x in inputs]
        self.outputs = [tuple(x) for x in outputs]
        self._fun = getattr(lib, name)
        self._fun.restype = ctypes.c_int
        self._fun.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        work = getattr(lib, f"{name}_work")
        work.restype = ctypes.c_int
        sizes = [_INT() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sizes])
        sz_arg, sz_res, sz_iw, sz_w = (s.value for s in sizes)
        self._in = [np.zeros(r * c) for _, r, c in self.inputs]
        self._out = [np.zeros(r * c) for _, r, c in self.outputs]
        # column-major views of the output buffers, made once (the copy-out is the hot part)
        self._views = [o.reshape((r, c), order="F") for o, (_, r, c) in zip(self._out, self.outputs)]
        self._iw = np.zeros(max(sz_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(sz_w, 1))
        self._arg = (ctypes.c_void_p * max(sz_arg, len(self._in)))(
            *[a.ctypes.data for a in self._in])
        self._res = (ctypes.c_void_p * max(sz_res, len(self._out)))(
            *[r.ctypes.data for r in self._out])
        self._call_args = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                           self._iw.ctypes.data, self._w.ctypes.data, 0)
        self._batch = getattr(lib, f"{name}_batch")
        self._batch.restype = ctypes.c_int
        self._batch.argtypes = [_INT] + [ctypes.c_void_p] * 6

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate at one point; inputs must already have the right sizes."""
        for buf, x in zip(self._in, args):
            buf[:] = x
        if self._fun(*self._call_args):
            raise RuntimeError(f"generated function {self.name} reported an error")
        return [v.copy() for v in self._views]

    def batch(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate at many points in one foreign call.

        Each input is either ``(npts, size)`` (one row per point) or ``(size,)``
        (the same for every point).  Outputs are ``(npts, rows, cols)``.
        """
        if len(args) != len(self.inputs):
            raise ValueError(f"{self.name}.batch takes {len(self.inputs)} inputs, got {len(args)}")
        rows = {np.shape(a)[0] for a in args if np.ndim(a) == 2}
        if len(rows) > 1:
            raise ValueError(f"{self.name}.batch: 2-D inputs must have the same number of rows "
                             f"(points), got {sorted(rows)}")
        npts = rows.pop() if rows else 1
        ins, strides = [], []
        for a, (name, r, c) in zip(args, self.inputs):
            a = np.ascontiguousarray(a, dtype=float)
            width = a.shape[-1] if a.ndim in (1, 2) else None
            if width != r * c:
                raise ValueError(f"{self.name}.batch: input {name} must be ({r * c},) or "
                                 f"(npts, {r * c}), got shape {a.shape}")
            ins.append(a)
            strides.append(r * c if a.ndim == 2 else 0)
        outs = [np.empty((npts, c, r)) for _, r, c in self.outputs]
        arg = (ctypes.c_void_p * len(ins))(*[a.ctypes.data for a in ins])
        res = (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])
        in_stride = (_INT * len(ins))(*strides)
        out_stride = (_INT * len(outs))(*[r * c for _, r, c in self.outputs])
        if self._batch(npts, arg, in_stride, res, out_stride, self._iw.ctypes.data,
                       self._w.ctypes.data):
            raise RuntimeError(f"generated function {self.name}_batch reported an error")
        # stored column-major per point: (npts, cols, rows) -> (npts, rows, cols)
        return [o.transpose(0, 2, 1) for o in outs]


class CompiledLibrary:
    """A loaded shared library with the functions listed in a manifest."""

    def __init__(self, path: Path, functions: dict):
        self.path = Path(path)
        self._lib = ctypes.CDLL(str(self.path))
        self.functions = {name: CompiledFunction(self._lib, name, spec["inputs"], spec["outputs"])
                          for name, spec in functions.items()}

    def __getitem__(self, name: str) -> CompiledFunction:
        return self.functions[name]
