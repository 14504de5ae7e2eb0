"""Parameter files: `flexarm params` round-trips; --params / --design-params reach simulate; bad files refused."""
from __future__ import annotations

import re

import pytest

from flexarm_runtime import ArmParams
from flexarm_runtime import cli
from flexarm_runtime.param_files import ParamFileError, format_params, load_params, parse_params
from flexarm_runtime.params import PARAM_UNITS


def test_format_has_one_line_per_parameter_in_model_order():
    text = format_params(ArmParams.nominal())
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert [ln.split(" = ")[0] for ln in lines] == list(ArmParams.names())
    for ln in lines:
        m = re.fullmatch(r"(\w+) = (\S+)  # (.+)", ln)
        assert m, ln
        assert m.group(3) == PARAM_UNITS[m.group(1)]
        assert float(m.group(2)) == getattr(ArmParams.nominal(), m.group(1))


def test_round_trip_is_exact_for_awkward_values():
    p = ArmParams.nominal().replace(m_p=1 / 3, J_p=1e-7, EI2=123456789.123456789, J1=0)
    assert parse_params(format_params(p)) == p


def test_cli_params_output_reads_back(capsys, tmp_path):
    assert cli.main(["params", "--set", "m_p=4.5", "--set", "J_p=1.125"]) == 0
    text = capsys.readouterr().out
    assert parse_params(text) == ArmParams.nominal().replace(m_p=4.5, J_p=1.125)
    out = tmp_path / "sub" / "arm.toml"
    assert cli.main(["params", "--params", _write(tmp_path, "a.toml", text), "--out", str(out)]) == 0
    assert load_params(out) == ArmParams.nominal().replace(m_p=4.5, J_p=1.125)


def test_partial_file_keeps_other_values(tmp_path):
    p = load_params(_write(tmp_path, "p.toml", "m_p = 5\nL2 = 0.9\n"))
    assert (p.m_p, p.L2, p.L1) == (5.0, 0.9, ArmParams.nominal().L1)


def _write(folder, name, text):
    path = folder / name
    path.write_text(text)
    return str(path)


BAD = [
    ("bogus = 1\n", ["bogus", "unknown"]),
    ('m_p = "4 kg"\n', ["m_p", "SI"]),
    ("m_p = true\n", ["m_p", "number"]),
    ("m_p = [4.0]\n", ["m_p", "number"]),
    ("m_p = -1.0\n", ["m_p", ">= 0"]),
    ("EI1 = 0\n", ["EI1", "> 0"]),
    ("L1 = nan\n", ["L1", "finite"]),
    ("m_p = = 1\n", ["malformed TOML"]),
    ("[arm]\nm_p = 1\n", ["arm"]),
]


@pytest.mark.parametrize("text, words", BAD)
def test_bad_files_raise_naming_file_and_key(tmp_path, text, words):
    path = _write(tmp_path, "bad.toml", text)
    with pytest.raises(ParamFileError) as info:
        load_params(path)
    msg = str(info.value)
    assert "bad.toml" in msg and "\n" not in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("option", ["--params", "--design-params"])
@pytest.mark.parametrize("text, words", BAD[:3] + BAD[7:8] + [(None, ["cannot read"])])
def test_cli_bad_file_exit_2_one_line_nothing_written(tmp_path, capsys, option, text, words):
    path = _write(tmp_path, "bad.toml", text) if text is not None else str(tmp_path / "missing.toml")
    out = tmp_path / "out"
    assert cli.main(["simulate", "3B", option, path, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and option in err
    for w in words:
        assert w in err
    assert not out.exists()


def test_cli_passes_plant_and_design_to_simulate(tmp_path, monkeypatch, capsys):
    """Plant = file, then the case's payload, then --set; design = the design file."""
    import flexarm_runtime.simulate as sim
    seen = {}

    class Stop(Exception):
        pass

    def fake(case, **kw):
        seen.update(kw, case=case)
        raise Stop

    monkeypatch.setattr(sim, "simulate", fake)
    plant_file = _write(tmp_path, "plant.toml", "L2 = 0.9\nm_p = 9.0\nJ_p = 2.0\nEI1 = 6000\n")
    design_file = _write(tmp_path, "design.toml", "m_p = 4.2\n")
    with pytest.raises(Stop):
        cli.main(["simulate", "3C", "--params", plant_file, "--design-params", design_file,
                  "--set", "EI1=7000"])
    nominal = ArmParams.nominal()
    assert seen["case"].id == "3C"
    # 3C's payload (3 kg, 0.75) overrides the file's; --set overrides both
    assert seen["plant"] == nominal.replace(L2=0.9, m_p=3.0, J_p=0.75, EI1=7000.0)
    assert seen["design_params"] == nominal.replace(m_p=4.2)
    with pytest.raises(Stop):
        cli.main(["simulate", "3B"])
    assert seen["plant"] == nominal and seen["design_params"] is None


def test_params_file_equals_set_and_design_params_changes_the_design(tmp_path, capsys):
    import json
    heavy = _write(tmp_path, "heavy.toml", format_params(ArmParams.nominal().replace(m_p=4.5)))

    def run(*extra):
        assert cli.main(["simulate", "3B", "--t-end", "3", "--json", *extra]) == 0
        out = json.loads(capsys.readouterr().out)
        out.pop("wall_s")
        return out

    by_file = run("--params", heavy)
    assert by_file == run("--set", "m_p=4.5")
    assert by_file != run()
    designed_heavy = run("--params", heavy, "--design-params", heavy)
    assert designed_heavy["u_m"] != by_file["u_m"]
