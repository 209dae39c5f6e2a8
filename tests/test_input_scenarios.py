"""Bad scenarios: every scenario field crossed with the kinds of bad value, generated from
the schema (the settings dataclasses), the limits between fields (a run shorter than a
sample, a step after the end, a reference without equilibrium) and files that are not
scenarios. Each must be refused in one line that names the file and the field (exit 2 on
the command line), never a traceback, a hang or a silent default. The commands' own
arguments are tests/test_input_commands.py.

A value of a "maybe" kind (negative, zero, empty) is legitimately valid for some fields
(a CoG shift of 0 m, a negative sideslip gain): then it must be taken as given.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from in_process import Completed, run_cli
from plant_scope import registered_plant_specs

from controller.errors import ConfigError
from controller.friction import FrictionEstimatorSettings
from controller.nmpc import NmpcSettings
from controller.supervisor import SupervisorSettings
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed import cli
from drift_testbed.config import build, parse_toml
from drift_testbed.scenario import (
    ConvergenceSettings,
    DriverTable,
    RunSettings,
    read_scenario_file,
    scenario_from_dict,
    switch_plant,
)

DATA = Path(__file__).parent / "data"
SHORT = DATA / "short-drift.toml"
SOURCE = "bad.toml"

# a valid scenario of each kind, as parsed dicts
DRIFT = read_scenario_file(SHORT)
CONVERGENCE = read_scenario_file(
    Path(__file__).parent.parent / "scenarios" / "nominal-convergence.toml")


def _sections():
    """(section path, dataclass, base scenario dict) for every part of the schema."""
    out = [("", RunSettings, DRIFT), ("vehicle", VehicleParams, DRIFT),
           ("vehicle.motor", MotorParams, DRIFT), ("nmpc", NmpcSettings, DRIFT),
           ("supervisor", SupervisorSettings, DRIFT),
           ("estimator", FrictionEstimatorSettings, DRIFT), ("driver", DriverTable, DRIFT),
           ("convergence", ConvergenceSettings, CONVERGENCE)]
    for spec in registered_plant_specs():  # built-ins (plug-ins: DRIFT_TESTBED_TEST_PLUGINS)
        base = copy.deepcopy(DRIFT)
        base["plant"] = {"type": spec.name}
        out.append((f"plant[{spec.name}]", spec.params_class, base))
    return out


def _fields():
    for section, cls, base in _sections():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kind = hints[f.name]
            if dataclasses.is_dataclass(kind):
                continue  # a nested section (vehicle.motor) has its own entries
            yield section, f.name, kind, base


FIELDS = list(_fields())


def _scalar(kind):
    """The scalar type of a field (float for Optional[float], the item type of a list)."""
    origin = typing.get_origin(kind)
    if origin in (tuple, list):
        return "list", typing.get_args(kind)[0]
    if origin is not None:  # Optional[X]
        return "optional", [a for a in typing.get_args(kind) if a is not type(None)][0]
    return "scalar", kind


# The kinds of bad value. "always": every field must refuse it. "maybe": some fields
# legitimately accept it.
def bad_values(kind) -> dict[str, tuple[str, list]]:
    shape, base = _scalar(kind)
    if shape == "list":
        item = 1.0 if base is float else "x"
        if typing.get_origin(base) in (tuple, list):  # list of states
            return {"wrong type": ("always", ["text", 5, {"a": 1}, [[1, "x", 3, 4, 5]]]),
                    "nan": ("always", [[[math.nan] * 5]]), "inf": ("always", [[[math.inf] * 5]]),
                    "huge": ("always", [[[1e300] * 5]]), "empty": ("always", [[]])}
        if base is str:
            return {"wrong type": ("always", [5, "text", [1.0], [[1.0]]]),
                    "empty": ("always", [[], [""]]), "huge": ("always", [["x" * 10_000]])}
        return {"wrong type": ("always", ["text", 5, {"a": 1}, [item, "x"], [[1.0]]]),
                "nan": ("always", [[math.nan]]), "inf": ("always", [[math.inf], [-math.inf]]),
                "huge": ("always", [[1e300], [0.0, 1e300]]), "empty": ("always", [[]]),
                "negative": ("maybe", [[-1.0]])}
    if base is bool:
        return {"wrong type": ("always", ["yes", 1, 0.5, [True]])}
    if base is str:
        return {"wrong type": ("always", [5, 1.5, True, ["x"], {"a": "b"}]),
                "huge": ("always", ["x" * 10_000]), "empty": ("maybe", [""])}
    numeric = {"nan": ("always", [math.nan]), "inf": ("always", [math.inf, -math.inf]),
               "negative": ("maybe", [-1, -1e6]), "zero": ("maybe", [0])}
    if base is int:
        return {"wrong type": ("always", ["text", 1.5, True, [1], {"a": 1}]),
                "huge": ("always", [10**15, -10**15]), **numeric}
    return {"wrong type": ("always", ["text", True, [1.0], {"a": 1}]),
            "huge": ("always", [1e300, -1e300, 1e30]), "empty": ("always", [""]), **numeric}


def with_value(base: dict, section: str, field: str, value) -> dict:
    data = copy.deepcopy(base)
    path = section.split("[")[0]
    node = data
    for key in [k for k in path.split(".") if k]:
        node = node.setdefault(key, {})
    node[field] = value
    return data


CASES = [(section, field, bad, need, value)
         for section, field, kind, base in FIELDS
         for bad, (need, values) in bad_values(kind).items()
         for value in values]


def _field_named(message: str, section: str, field: str) -> bool:
    path = section.split("[")[0]
    dotted = f"{path}.{field}" if path else field
    return dotted in message or f"{field}:" in message or f".{field}" in message


@pytest.mark.parametrize("section, field, bad, need, value", CASES,
                         ids=[f"{c[0] or 'top'}.{c[1]}-{c[2]}-{i}" for i, c in enumerate(CASES)])
def test_every_field_refuses_bad_values_in_one_line(section, field, bad, need, value):
    base = next(b for s, f, _k, b in FIELDS if s == section and f == field)
    data = with_value(base, section, field, value)
    try:
        scenario_from_dict(data, SOURCE)
    except ConfigError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 400
        assert text.startswith(SOURCE) and _field_named(text, section, field), text
        return
    assert need == "maybe", f"{section}.{field} = {value!r:.60} ({bad}) was accepted"


# the same property, with hypothesis drawing the values: any huge or non-finite number,
# any text where a number belongs, is refused in one line naming the field
NUMERIC = [(s, f, b) for s, f, k, b in FIELDS if _scalar(k)[1] in (int, float)
           and _scalar(k)[0] != "list"]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(NUMERIC),
       value=st.one_of(st.floats(min_value=1e12, allow_infinity=True),
                       st.floats(max_value=-1e12, allow_infinity=True),
                       st.just(math.nan), st.text(max_size=20),
                       st.lists(st.floats(allow_nan=False), max_size=3)))
def test_generated_numbers_out_of_any_range_are_refused(case, value):
    section, field, base = case
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(with_value(base, section, field, value), SOURCE)
    assert "\n" not in str(err.value) and _field_named(str(err.value), section, field)


@pytest.mark.parametrize("section", ["plant", "vehicle", "nmpc", "supervisor", "driver"])
@pytest.mark.parametrize("value", [5, "text", [1, 2], True])
def test_a_section_given_as_a_scalar_or_list_is_refused(section, value):
    data = copy.deepcopy(DRIFT)
    data[section] = value
    with pytest.raises(ConfigError, match=rf"^{SOURCE}: {section}: expected a table"):
        scenario_from_dict(data, SOURCE)


@pytest.mark.parametrize("field", ["name", "kind", "duration_s"])
def test_required_top_level_keys(field):
    data = copy.deepcopy(DRIFT)
    del data[field]
    with pytest.raises(ConfigError, match=rf"^{SOURCE}: {field}: missing$"):
        scenario_from_dict(data, SOURCE)


@pytest.mark.parametrize("name", ["../escape", "/etc/x", "a/b", "", ".hidden", "a" * 101,
                                  "x..y", "sp ace", "nul\x00"])
def test_a_scenario_name_is_a_name_not_a_path(name):
    with pytest.raises(ConfigError, match=r": name: .* is not a name"):
        scenario_from_dict({**DRIFT, "name": name}, SOURCE)


@pytest.mark.parametrize("sample_time", [0.0105, 0.0005, 0.0001, 0.0015])
def test_the_sample_time_is_a_whole_number_of_plant_steps(sample_time):
    data = with_value(DRIFT, "nmpc", "sample_time_s", sample_time)
    with pytest.raises(ConfigError, match="nmpc.sample_time_s: .* whole multiple"):
        scenario_from_dict(data, SOURCE)


def test_a_model_is_a_registered_name_not_a_path():
    for model in ("../../../etc/passwd", "/tmp/car", "no_such_car"):
        data = with_value(DRIFT, "plant", "model", model)
        with pytest.raises(ConfigError, match="plant.model: unknown MuJoCo model"):
            scenario_from_dict(data, SOURCE)


# --- files ---------------------------------------------------------------------------------

def _clean(out: Completed, code: int = 2) -> str:
    assert out.returncode == code, out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert 1 <= len(lines) <= 3, out.stderr
    return out.stderr


@pytest.mark.parametrize("content, message", [
    (b"\xff\xfe\x00\x01binary", "not UTF-8"),
    (("a = " + "[" * 5000 + "]" * 5000).encode(), "nested deeper"),
    (("[a]\n" + "".join(f"[{'a.' * i}b]\n" for i in range(1, 30))).encode(), "nested deeper"),
    (b"name = 'x'\nkind = 'drift'\n[[[", "not valid TOML"),
    (b"", "name: missing"),
    (b"x" * 2_000_000, "larger than"),
])
def test_files_that_are_not_scenarios(tmp_path, content, message):
    p = tmp_path / "s.toml"
    p.write_bytes(content)
    err = _clean(run_cli("run", str(p), "--out", str(tmp_path / "out")))
    assert message in err and str(p) in err
    assert not (tmp_path / "out").exists()  # nothing written for a refused input


def test_a_folder_or_missing_file_as_scenario(tmp_path):
    assert "not found" in _clean(run_cli("run", str(tmp_path / "none.toml")))
    (tmp_path / "d.toml").mkdir()
    assert "is a folder, not a scenario file" in _clean(run_cli("run", str(tmp_path / "d.toml")))


# --- the commands' own arguments -----------------------------------------------------------


def test_huge_numbers_are_one_line_errors():
    digits = "9" * 400
    with pytest.raises(ConfigError, match=r"duration_s: must be finite, got an integer of 400"):
        scenario_from_dict({**read_scenario_file(DATA / "short-drift.toml"),
                            "duration_s": int(digits)}, "x.toml")
    with pytest.raises(ConfigError, match="x.toml: not valid TOML"):
        parse_toml(f"duration_s = {'9' * 5000}\n", "x.toml")


def test_a_run_shorter_than_one_sample_is_refused():
    data = {**read_scenario_file(DATA / "short-drift.toml"), "duration_s": 0.005}
    with pytest.raises(ConfigError, match="duration_s: 0.005 s is shorter than one controller "
                                          "sample"):
        scenario_from_dict(data, "x.toml")


def test_a_plant_section_that_is_not_a_table_stays_an_error_with_plant():
    with pytest.raises(ConfigError, match="plant: expected a table, got 3"):
        switch_plant({"plant": 3}, "single-track")


def test_build_reports_overflowing_floats_by_field():
    from controller.vehicle import VehicleParams

    with pytest.raises(ConfigError, match="vehicle.mass_kg: must be finite"):
        build(VehicleParams, {"mass_kg": 10**400}, "vehicle")
    assert math.isfinite(build(VehicleParams, {"mass_kg": 1500}, "vehicle").mass_kg)


def test_a_folder_is_not_a_scenario_file(tmp_path):
    from drift_testbed.scenario import resolve

    with pytest.raises(ConfigError, match="is a folder, not a scenario file"):
        resolve(str(tmp_path))


def test_a_friction_step_after_the_end_is_refused():
    data = read_scenario_file(DATA / "short-drift.toml")
    data = {**data, "duration_s": 2.0, "plant": {**data["plant"], "friction_step_time_s": 100.0}}
    with pytest.raises(ConfigError, match="friction_step_time_s: 100 s is not before the end"):
        scenario_from_dict(data, "x.toml")


def test_a_latency_as_long_as_the_run_is_refused():
    data = read_scenario_file(DATA / "short-drift.toml")
    data = {**data, "duration_s": 0.5, "plant": {**data["plant"], "latency_s": 1.0}}
    with pytest.raises(ConfigError, match="plant.latency_s: 1 s is not shorter than the run"):
        scenario_from_dict(data, "x.toml")


def test_a_convergence_reference_without_equilibrium_names_the_fields(tmp_path, capsys):
    rc = cli.main(["run", "nominal-convergence", "--out", str(tmp_path), "--quiet",
                   "--set", "convergence.sideslip_ref_rad=1.5"])
    err = capsys.readouterr().err
    assert rc == 2 and "nominal-convergence.toml: convergence.speed_ref_mps / " \
                       "sideslip_ref_rad: no equilibrium at V = 20.0 m/s, beta = 1.5 rad" in err
