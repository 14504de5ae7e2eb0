"""Hardening: concurrent derives and first compiles (real processes), interrupted derive,
determinism, and a failing case inside `reproduce`."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
FLEXARM = str(Path(sys.executable).with_name("flexarm"))


def _env(**extra):
    env = dict(os.environ)
    env.update(extra)
    return env


def test_two_concurrent_derives_of_the_same_n_leave_a_consistent_model(tmp_path):
    """Both processes finish; what is left is one complete, loadable model (the lock serialises them)."""
    cmd = [PY, "-m", "derive", "--n", "1", "--out", str(tmp_path)]
    procs = [subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".n1.") and "lock" not in p.name]
    assert leftovers == []
    check = subprocess.run([PY, "-c", f"from flexarm_runtime import load_model; "
                            f"m = load_model(1, root={str(tmp_path)!r}); print(m.k)"],
                           cwd=REPO, capture_output=True, text=True,
                           env=_env(FLEXARM_CACHE_DIR=str(tmp_path / "cache")), timeout=300)
    assert check.returncode == 0, check.stderr
    assert check.stdout.strip() == "4"


def test_interrupted_derive_leaves_the_old_code_intact(tmp_path, monkeypatch):
    from derive import codegen
    source, serial, functions = codegen.render(1)
    target = codegen.write_model(1, source, serial, functions, tmp_path)
    before = {p.name: p.read_bytes() for p in target.iterdir()}

    def boom(*args):
        raise KeyboardInterrupt("interrupted while writing the manifest")

    monkeypatch.setattr(codegen, "file_hash", boom)
    with pytest.raises(KeyboardInterrupt):
        codegen.write_model(1, source + "/* changed */\n", serial, functions, tmp_path)
    after = {p.name: p.read_bytes() for p in target.iterdir()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []


def test_compile_cache_survives_a_concurrent_first_use(tmp_path):
    """Two processes compile the same library into an empty cache at once: both load it."""
    code = ("from flexarm_runtime import ArmParams, load_model; import numpy as np; "
            "m = load_model(2); z = np.zeros(6); print(m.grad_V(z, ArmParams.nominal())[0])")
    env = _env(FLEXARM_CACHE_DIR=str(tmp_path))
    procs = [subprocess.Popen([PY, "-c", code], cwd=REPO, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert outs[0][0] == outs[1][0]
    libs = list(tmp_path.glob("flexarm_model_n2_*.so"))
    assert len(libs) == 1
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_same_command_twice_gives_byte_identical_metrics(tmp_path):
    for d in ("a", "b"):
        r = subprocess.run([FLEXARM, "simulate", "4A", "--out", str(tmp_path / d)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    for name in ("4A.json", "4A.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_reproduce_reports_the_other_cases_when_one_fails(monkeypatch, capsys):
    import flexarm_runtime.cases as cases
    import flexarm_runtime.report as report
    from flexarm_runtime import cli

    keep = {cid: c for cid, c in cases.all_cases().items() if cid in ("3A", "3C", "3F")}
    monkeypatch.setattr(cases, "all_cases", lambda: keep)
    monkeypatch.setattr(report, "extra_jobs", lambda: {})
    real = report.simulate

    def flaky(cid, **options):
        if cid == "3C":
            raise RuntimeError("injected failure")
        return real(cid, **options)

    monkeypatch.setattr(report, "simulate", flaky)
    status = cli.main(["reproduce", "--json", "--workers", "1"])
    out, err = capsys.readouterr()
    assert status == 1
    doc = json.loads(out)
    assert doc["cases"]["3A"]["outcome"] == "ok" and doc["cases"]["3F"]["outcome"] == "ok"
    assert "injected failure" in doc["cases"]["3C"]["error"]
    assert err.count("\n") == 1 and "3C" in err


def test_derive_beyond_the_limit_is_refused_with_the_limit():
    from derive import MAX_MODES
    r = subprocess.run([FLEXARM, "derive", "--n", str(MAX_MODES + 1)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and str(MAX_MODES) in r.stderr and "Traceback" not in r.stderr
