"""Symbolic derivation of the two-link elastic arm (SymPy) and its rendering to C (CasADi).

Pipeline, one module per step:

* :mod:`derive.modes`     -- clamped-free roots and dimensionless modal integrals (mpmath);
* :mod:`derive.energies`  -- kinetic and potential energy of MODEL.md (SymPy);
* :mod:`derive.lagrange`  -- D(z), h(z, zd), dV/dz, d2V/dz2, tip deflections (SymPy);
* :mod:`derive.to_casadi` -- SymPy expressions to CasADi SX graphs;
* :mod:`derive.functions` -- the named CasADi functions (model, forward dynamics, linearisations);
* :mod:`derive.codegen`   -- render C, write ``generated/n<N>/`` atomically with a manifest;
* :mod:`derive.fingerprint`, :mod:`derive.c_templates` -- content hashes and the C batch loop,
  free of SymPy/CasADi imports so the runtime can use them.

Run ``python -m derive --n N`` (what ``make derive N=N`` and ``flexarm derive`` call).
"""

#: Physical parameters in the order they enter every generated function (MODEL.md).
PARAM_NAMES = ("L1", "L2", "rho1", "rho2", "EI1", "EI2", "m_h", "J_h", "J1", "m_p", "J_p", "g")

#: Largest n that derives in reasonable time on a 2-core machine (see bench/RESULTS.md).
MAX_MODES = 8

__all__ = ["PARAM_NAMES", "MAX_MODES"]
