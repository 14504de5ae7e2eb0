"""The committed generated/n2 is what the derivation produces, and stale code is refused."""
from __future__ import annotations

import hashlib
import json
import shutil

import casadi
import pytest
import sympy

from derive.codegen import derive_model
from derive.fingerprint import GENERATED_DIR, derivation_hash
from flexarm_runtime import StaleModelError, load_model

COMMITTED = GENERATED_DIR / "n2"
FILES = ("flexarm_model_n2.c", "functions.json", "manifest.json")


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def rederived(tmp_path_factory):
    root = tmp_path_factory.mktemp("rederive")
    return derive_model(2, root=root)


@pytest.mark.parametrize("name", FILES)
def test_committed_code_is_reproduced_byte_for_byte(rederived, name):
    assert (rederived / name).read_bytes() == (COMMITTED / name).read_bytes(), \
        f"generated/n2/{name} differs from a fresh derivation: run `make derive N=2`"


def test_manifest_fields():
    manifest = json.loads((COMMITTED / "manifest.json").read_text())
    for field in ("n", "param_names", "derivation_sha256", "c_sha256", "casadi_version",
                  "sympy_version", "functions", "library"):
        assert field in manifest, field
    assert manifest["n"] == 2 and manifest["k"] == 6
    assert manifest["param_names"] == ["L1", "L2", "rho1", "rho2", "EI1", "EI2", "m_h", "J_h",
                                       "J1", "m_p", "J_p", "g"]
    assert manifest["derivation_sha256"] == derivation_hash(2)
    assert manifest["c_sha256"] == _sha(COMMITTED / f"{manifest['library']}.c")
    assert manifest["functions_sha256"] == _sha(COMMITTED / "functions.json")
    assert manifest["casadi_version"] == casadi.__version__
    assert manifest["sympy_version"] == sympy.__version__
    assert set(manifest["functions"]) == {
        "mass_matrix", "h", "grad_V", "hess_V", "tip_deflection", "energy", "dynamics_terms",
        "forward_dynamics", "inversion_terms", "linearize_inverse", "linearize_plant"}
    # argument names and sizes of the INTERFACE (k = 6, nx = 14)
    fi = manifest["functions"]["linearize_inverse"]
    assert fi["inputs"] == [["z_star", 6, 1], ["p", 12, 1], ["G0", 2, 1], ["G1", 2, 1], ["G2", 2, 1]]
    assert fi["outputs"] == [["A_tilde", 14, 14], ["B_tilde", 14, 2]]


def test_derivation_hash_depends_on_n():
    assert derivation_hash(2) != derivation_hash(3)


# --- refusal of stale or damaged code -------------------------------------------------


@pytest.fixture()
def copy_root(tmp_path):
    """A private copy of generated/n2 under a temporary root."""
    shutil.copytree(COMMITTED, tmp_path / "n2")
    return tmp_path


def _refused(root, n=2):
    with pytest.raises(StaleModelError) as info:
        load_model(n, root=root)
    assert f"make derive N={n}" in str(info.value)
    return str(info.value)


def test_untouched_copy_loads(copy_root, nominal):
    m = load_model(2, root=copy_root)
    assert m.n == 2 and m.mass_matrix([0.0] * 6, nominal).shape == (6, 6)


def test_one_byte_edit_of_c_is_refused(copy_root, nominal):
    c = copy_root / "n2" / "flexarm_model_n2.c"
    # load once first: a model already loaded must not be served from memory afterwards
    load_model(2, root=copy_root)
    data = bytearray(c.read_bytes())
    i = data.index(b"casadi_real")           # inside the code, not a comment at the top
    data[i] = ord("C")
    c.write_bytes(bytes(data))
    msg = _refused(copy_root)
    assert "flexarm_model_n2.c" in msg


def test_truncated_c_is_refused(copy_root):
    c = copy_root / "n2" / "flexarm_model_n2.c"
    c.write_bytes(c.read_bytes()[: c.stat().st_size // 2])
    _refused(copy_root)


def test_missing_c_is_refused(copy_root):
    (copy_root / "n2" / "flexarm_model_n2.c").unlink()
    _refused(copy_root)


def test_edited_functions_json_is_refused(copy_root):
    f = copy_root / "n2" / "functions.json"
    f.write_text(f.read_text().replace('"h"', '"H"', 1))
    msg = _refused(copy_root)
    assert "functions.json" in msg


def test_wrong_derivation_hash_is_refused(copy_root):
    mpath = copy_root / "n2" / "manifest.json"
    manifest = json.loads(mpath.read_text())
    manifest["derivation_sha256"] = "0" * 64
    mpath.write_text(json.dumps(manifest, indent=1) + "\n")
    msg = _refused(copy_root)
    assert "derive/" in msg


def test_manifest_for_other_n_is_refused(copy_root):
    mpath = copy_root / "n2" / "manifest.json"
    manifest = json.loads(mpath.read_text())
    manifest["n"] = 3
    mpath.write_text(json.dumps(manifest))
    _refused(copy_root)


def test_unreadable_manifest_is_refused(copy_root):
    (copy_root / "n2" / "manifest.json").write_text("{not json")
    _refused(copy_root)


def test_missing_n_is_refused(copy_root):
    msg = _refused(copy_root, n=7)
    assert "n=7" in msg
