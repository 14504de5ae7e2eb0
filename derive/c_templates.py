"""C text added to CasADi's generated code (no heavy imports: the runtime uses it too)."""
from __future__ import annotations

__all__ = ["batch_loop"]

BATCH_TEMPLATE = """
/* {name}_batch: evaluate {name} at npts points.  arg[i] advances by in_stride[i]
   doubles per point (0 broadcasts), res[j] by out_stride[j].  Returns non-zero on error. */
CASADI_SYMBOL_EXPORT int {name}_batch(casadi_int npts, const casadi_real** arg,
    const casadi_int* in_stride, casadi_real** res, const casadi_int* out_stride,
    casadi_int* iw, casadi_real* w) {{
  const casadi_real* a[{n_in}];
  casadi_real* r[{n_out}];
  casadi_int t, i;
  for (t = 0; t < npts; ++t) {{
    for (i = 0; i < {n_in}; ++i) a[i] = arg[i] + t * in_stride[i];
    for (i = 0; i < {n_out}; ++i) r[i] = res[i] + t * out_stride[i];
    if ({name}(a, r, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""


def batch_loop(name: str, n_in: int, n_out: int) -> str:
    """``<name>_batch``: a C loop evaluating CasADi function ``name`` at many points."""
    return BATCH_TEMPLATE.format(name=name, n_in=n_in, n_out=n_out)
