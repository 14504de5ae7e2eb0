"""Render, write and compile the standalone C99 controller of ``flexarm export-controller``.

Three separate steps: :func:`render` returns the texts (``flexarm_ctrl.h``,
``flexarm_ctrl.c``, ``main.c``) of an :class:`~.export_design.ExportSpec`;
:func:`write_export` writes them atomically into a folder; :func:`compile_c`
runs the system compiler (``$CC``, default ``cc``) on them.

The laws' arithmetic is CasADi's C code generator output for the SX laws of
:mod:`.export_design`, reduced to its ``static`` evaluation functions (no
CasADi runtime, no allocation: the generated code keeps its intermediates in
local variables).  The memory update, the switching logic and the checks are
hand-written C (:mod:`.export_template`).  Compiled with ``-std=c99`` the
compiler contracts no multiply-adds, so the C does, operation for operation,
what :class:`~.export_design.ReferenceController` does.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from .export_design import CODES, ExportSpec
from .export_template import HEADER, MAIN, RULES, SOURCE, STEP_INVERSE, STEP_PLANT

__all__ = ["render", "write_export", "compile_c", "casadi_c", "FILES", "STRICT_FLAGS",
           "ctypes_structs"]

FILES = ("flexarm_ctrl.h", "flexarm_ctrl.c", "main.c")
#: Flags the test and the header's build line use; the code compiles without a warning.
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-O2")
_FORBIDDEN = ("malloc", "calloc", "realloc", "free(", "stdlib.h", "casadi_alloc")


def _num(v) -> str:
    return repr(float(v)) if np.isfinite(v) else "NAN"


def _decl(ctype, name, shape) -> str:
    return f"{ctype} {name}" + "".join(f"[{d}]" for d in shape)


def _init(value, ctype) -> str:
    a = np.asarray(value)
    if a.ndim == 0:
        return str(int(a)) if ctype == "int" else _num(a)
    return "{" + ", ".join(_init(v, ctype) for v in a) + "}"


def casadi_c(spec: ExportSpec) -> tuple[str, dict]:
    """CasADi's C for the spec's laws, cut to the static evaluation functions.

    Returns ``(text, info)``, info mapping a law's name to its C function name
    and work sizes ``(sz_arg, sz_res, sz_iw, sz_w, uses_w)``.  Raises
    RuntimeError if the generated text holds anything that allocates.
    """
    gen = ca.CodeGenerator("flexarm_ctrl_cg", {"with_header": False, "casadi_real": "double",
                                              "casadi_int": "int", "with_export": False})
    for f in spec.laws.values():
        gen.add(f)
    text = gen.dump()
    aux = text[text.index("#include <math.h>"):text.index("/* Configuration")]
    aux = aux.replace("#include <math.h>\n", "")
    aux = re.sub(r"^(casadi_real|casadi_int|void|int) (casadi_\w+\()", r"static \1 \2", aux,
                 flags=re.M)
    bodies, info = [], {}
    for name in spec.laws:
        m = re.search(r"^int %s\(.*?\)\s*\{\s*return (casadi_f\d+)\(" % name, text, re.M | re.S)
        cfun = m.group(1)
        b = re.search(r"^static int %s\(.*?^\}\n" % cfun, text, re.M | re.S).group(0)
        b = b.replace("{\n", "{\n  (void)iw; (void)w; (void)mem;\n", 1)
        bodies.append(f"/* {name}: {spec.laws[name].__str__().strip()} */\n{b}")
        f = spec.laws[name]
        uses_w = bool(re.search(r"\bw\s*[\[+]", b))
        info[name] = (cfun, f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w(), uses_w)
    body = "\n".join(bodies)
    sparsity = [ln for ln in text.splitlines()
                if ln.startswith("static const casadi_int casadi_s")
                and re.search(r"\b%s\b" % ln.split()[3].split("[")[0], body)]
    out = ("/* ---- CasADi " + ca.__version__ + " generated laws (reduced: static evaluation "
           "functions only) ---- */\n#define CASADI_PREFIX(ID) flexarm_ctrl_cg_ ## ID\n"
           + aux + "\n".join(sparsity) + "\n\n" + body)
    bad = [w for w in _FORBIDDEN if w in out]
    if bad:
        raise RuntimeError(f"generated law code contains {bad}: it would allocate")
    return out, info


def _law_call(spec: ExportSpec, info: dict, name: str, outs: list[str]) -> str:
    cfun, sz_arg, sz_res, sz_iw, sz_w, uses_w = info[name]
    lines = ["{", f"        const double *arg[{max(sz_arg, 1)}];",
             f"        double *res[{max(sz_res, 1)}];"]
    if sz_iw:
        lines.append(f"        int iw[{sz_iw}];")
    if uses_w:
        lines.append(f"        double w[{max(sz_w, 1)}];")
    if any(src == "switched" for _, src in spec.law_inputs[name]):
        lines.append("        double s_on = (double)m.switched;")
    for i, (nm, src) in enumerate(spec.law_inputs[name]):
        ref = {"x": "x", "mem": f"m.{nm}", "switched": "&s_on",
               "param": f"&p->{nm}[0][0]" if nm == "F" else f"p->{nm}"}[src]
        if src == "mem" and not dict((f[0], f[2]) for f in spec.memory)[nm]:
            ref = f"&m.{nm}"
        lines.append(f"        arg[{i}] = {ref};")
    for i, o in enumerate(outs):
        lines.append(f"        res[{i}] = {o};")
    iw, w = ("iw" if sz_iw else "0"), ("w" if uses_w else "0")
    lines.append(f"        {cfun}(arg, res, {iw}, {w}, 0);")
    lines.append("    }")
    return "\n".join(lines)


def render(spec: ExportSpec) -> dict[str, str]:
    """The three files' texts by name (:data:`FILES`)."""
    cg, info = casadi_c(spec)
    sub = {
        "CASE": spec.case.id, "TITLE": spec.case.title, "N": spec.n, "K": spec.k, "NX": spec.nx,
        "RATE": _num(spec.rate), "NOTES": "\n".join(f" * {x}" for x in spec.notes),
        "PARAM_FIELDS": "\n".join(f"    {_decl(ct, nm, sh)};  /* {doc} */"
                                  for nm, ct, sh, doc in spec.params),
        "MEM_FIELDS": "\n".join(f"    {_decl(ct, nm, sh)};  /* {doc} */"
                                for nm, ct, sh, doc in spec.memory),
        "CODE_DEFS": "\n".join(f"#define FLEXARM_CTRL_{k} ({v})" for k, v in CODES.items()),
        "FLAGS": " ".join(STRICT_FLAGS), "RULE": RULES[spec.kind],
    }
    sub["DEFAULTS"] = ",\n".join(f"    /* .{nm} */ {_init(spec.defaults[nm], ct)}"
                                 for nm, ct, _, _ in spec.params)
    lines = [f"    for (i = 0; i < {sh[0]}; ++i) s->{nm}[i] = 0.0;" if sh else
             f"    s->{nm} = {'0' if ct == 'int' else '0.0'};" for nm, ct, sh, _ in spec.memory]
    if spec.kind == "plant":
        lines += ["    for (i = 0; i < 4; ++i) s->beta[i] = p->beta0[i];", "    s->eps = p->eps0;"]
    sub["MEM_INIT"] = "\n".join(lines)
    if spec.kind == "inverse":
        sub["STEP"] = STEP_INVERSE.replace("@LAW@", _law_call(spec, info, "law", ["u"]))
        sub["KIND"] = "inverse"
    else:
        adaptive = (_law_call(spec, info, "adaptive", ["u", "m.beta_rate"]) if "adaptive" in info
                    else "{ u[0] = 0.0; u[1] = 0.0; }")
        sub["STEP"] = (STEP_PLANT.replace("@ADAPTIVE@", adaptive)
                       .replace("@STAB@", _law_call(spec, info, "stab", ["u"])))
        sub["KIND"] = "plant"
    out = {}
    for fname, tmpl in zip(FILES, (HEADER, SOURCE, MAIN)):
        text = tmpl.replace("@CASADI@", cg)
        for key, val in sub.items():
            text = text.replace(f"@{key}@", str(val))
        leftover = re.findall(r"@[A-Z_]+@", text)
        if leftover:
            raise RuntimeError(f"template {fname}: unfilled {sorted(set(leftover))}")
        out[fname] = text
    return out


def write_export(texts: dict[str, str], out_dir) -> list[Path]:
    """Write each file atomically (temporary file in ``out_dir``, then rename); return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in texts.items():
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-", dir=out_dir)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.replace(tmp, out_dir / name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        paths.append(out_dir / name)
    return paths


def compile_c(sources, output, flags=STRICT_FLAGS, extra=()) -> str:
    """Compile ``sources`` to ``output`` with ``$CC`` (default cc) and ``-lm``; return stderr.

    Raises RuntimeError with the compiler's message if it fails.
    """
    cc = shlex.split(os.environ.get("CC", "cc"))
    cmd = [*cc, *flags, *extra, "-o", str(output), *map(str, sources), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except FileNotFoundError:
        raise RuntimeError(f"C compiler {cc[0]!r} not found; install gcc or set CC") from None
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr.strip()}")
    return proc.stderr


def ctypes_structs(spec: ExportSpec):
    """ctypes mirrors ``(Params, State)`` of the generated structs (same fields, same order)."""
    import ctypes

    def fields(spec_fields):
        out = []
        for nm, ct, sh, _ in spec_fields:
            t = ctypes.c_int if ct == "int" else ctypes.c_double
            for d in reversed(sh):
                t = t * d
            out.append((nm, t))
        return out

    class Params(ctypes.Structure):
        _fields_ = fields(spec.params)

    class State(ctypes.Structure):
        _fields_ = fields(spec.memory)

    return Params, State
