"""Rig parameter files: loading, validation (every problem at once), presets, TOML round trip."""

import math

import pytest

from fsms.params import ParamsError, list_presets, load_params, params_from_dict, to_toml

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

GOOD = {
    "name": "t",
    "beam": {"length": 0.81, "E": 7.1e10, "I": 2.97e-10, "mass_per_length": 0.32,
             "thickness": 0.0052},
    "micro": {"links": [{"length": 0.3, "mass": 0.45}]},
}


def test_presets_load_and_round_trip():
    names = list_presets()
    assert {"table1", "paper", "paper-eq17", "two-link"} <= set(names)
    for name in names:
        p = load_params(name)
        again = params_from_dict(tomllib.loads(to_toml(p)), source=name)
        assert again == p, name


def test_link_defaults():
    p = params_from_dict(GOOD)
    assert p.links[0].com == pytest.approx(0.15)
    assert p.links[0].inertia == 0.0
    assert p.model.basis == "polynomial" and p.model.formulation == "full"


def test_all_problems_reported_together(tmp_path):
    # acceptance: a negative length, an unknown key and a missing mass in one message
    text = """
name = "bad"
[beam]
length = -0.81
E = 7.1e10
I = 2.97e-10
mass_per_length = 0.32
thickness = 0.0052
colour = "red"
[[micro.links]]
length = 0.3
"""
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParamsError) as err:
        load_params(f)
    msg = str(err.value)
    assert "\n" not in msg
    assert "beam.length must be > 0 (got -0.81)" in msg
    assert "unknown key 'beam.colour'" in msg
    assert "missing micro.links[0].mass" in msg


@pytest.mark.parametrize("section, key, value, fragment", [
    ("beam", "E", 0.0, "beam.E must be > 0"),
    ("beam", "I", math.nan, "beam.I must be finite"),
    ("beam", "length", math.inf, "beam.length must be finite"),
    ("beam", "thickness", "thin", "beam.thickness must be a number"),
    ("beam", "gauge_position", 2.0, "gauge_position must lie on the beam"),
    ("beam", "damping_ratio", -0.1, "beam.damping_ratio must be >= 0"),
    ("model", "modes", 0, "model.modes must be between 1 and 12"),
    ("model", "modes", 40, "model.modes must be between 1 and 12"),
    ("model", "modes", 2.5, "model.modes must be an integer"),
    ("model", "basis", "spline", "model.basis must be one of"),
    ("model", "formulation", "exact", "model.formulation must be one of"),
    ("macro", "radius", -1.0, "macro.radius must be >= 0"),
])
def test_bad_values(section, key, value, fragment):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in GOOD.items()}
    data.setdefault(section, {})
    data[section] = dict(data[section], **{key: value})
    with pytest.raises(ParamsError, match=fragment):
        params_from_dict(data)


def test_structure_errors():
    data = dict(GOOD, micro={"links": []})
    with pytest.raises(ParamsError, match="1 to 3 links"):
        params_from_dict(data)
    four = dict(GOOD, micro={"links": [{"length": 0.1, "mass": 0.1}] * 4})
    with pytest.raises(ParamsError, match="1 to 3 links"):
        params_from_dict(four)
    two = dict(GOOD, micro={"links": [{"length": 0.1, "mass": 0.1}] * 2},
               model={"formulation": "paper"})
    with pytest.raises(ParamsError, match="formulation 'paper' describes exactly 1 link"):
        params_from_dict(two)
    with pytest.raises(ParamsError, match="com must be <= its length"):
        params_from_dict(dict(GOOD, micro={"links": [{"length": 0.1, "mass": 0.1, "com": 0.2}]}))
    with pytest.raises(ParamsError, match="needs a \\[lumped\\] section"):
        params_from_dict({"model": {"formulation": "lumped"}})


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(ParamsError, match="unknown preset 'nope'"):
        load_params("nope")
    with pytest.raises(ParamsError, match="not found"):
        load_params(tmp_path / "missing.toml")
    bad = tmp_path / "syntax.toml"
    bad.write_text("[beam\nlength = 1")
    with pytest.raises(ParamsError, match="TOML syntax error"):
        load_params(bad)


def test_with_model_validates():
    p = load_params("table1")
    assert p.with_model(n_modes=3, basis="junkins").model.modes == 3
    with pytest.raises(ParamsError, match="between 1 and 12"):
        p.with_model(n_modes=13)
