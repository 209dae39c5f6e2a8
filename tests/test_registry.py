"""Plant and controller registries, the --plant switch, the seed, and packaging."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import tomllib
from pathlib import Path

import numpy as np
import pytest
from plant_scope import example_plant_spec, registered_plant_specs

from controller.errors import ConfigError
from drift_testbed import cli, entry_points
from drift_testbed.controllers import controller_names
from drift_testbed.controllers.api import DriverInput
from drift_testbed.controllers.passthrough import DriverPassThrough
from drift_testbed.plants import (
    PlanarState,
    PlantSpec,
    builtin_plant_names,
    get_plant_spec,
    make_plant,
    plant_names,
    registry,
)
from drift_testbed.plants.common import FRICTION_STEP_FIELDS, common_fields
from drift_testbed.plants.perturbations import Perturbation
from drift_testbed.scenario import load, read_scenario_file, scenario_from_dict, switch_plant

ROOT = Path(__file__).parent.parent
SHORT = Path(__file__).parent / "data" / "short-drift.toml"


def test_built_in_plants_and_controllers_are_registered_by_entry_point():
    assert {"mujoco", "single-track"} <= set(plant_names())
    assert {"assisted", "driver"} <= set(controller_names())
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "entry-points"]
    # the built-ins are exactly pyproject's entry points, whatever else is installed
    assert set(declared["drift_testbed.plants"]) == set(builtin_plant_names())


def test_unknown_plant_or_controller_names_the_field(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SHORT.read_text().replace('type = "mujoco"', 'type = "carla"'))
    with pytest.raises(ConfigError, match=r"plant.type: unknown plant 'carla' \(registered: "):
        load(str(p))
    with pytest.raises(ConfigError, match="controller: unknown controller 'pid'"):
        load(str(SHORT), controller="pid")


def test_plant_switch_keeps_shared_fields_and_drops_the_others():
    notes = []
    sc = load(str(SHORT), ["plant.friction_scale=0.9"], plant="single-track", notes=notes)
    assert sc.plant_name == "single-track" and sc.plant.friction_scale == 0.9
    assert notes == ["--plant single-track: dropped [plant] fields it does not model: model"]
    # --set comes after the switch, so a field the new plant lacks is an error naming it
    with pytest.raises(ConfigError, match="plant.model: unknown key"):
        load(str(SHORT), ["plant.model='rwd_car'"], plant="single-track")


def test_the_scenario_seed_reaches_the_plant():
    def noisy(seed):
        sc = load(str(SHORT), ["plant.noise_sideslip_rad=0.01", f"seed={seed}"],
                  plant="single-track")
        plant = sc.build_plant()
        plant.reset(PlanarState(speed_mps=15.0))
        return np.array([plant.measure() for _ in range(5)])

    np.testing.assert_array_equal(noisy(1), noisy(1))
    assert not np.array_equal(noisy(1), noisy(2))


def test_make_plant_checks_the_params_type():
    with pytest.raises(ConfigError, match="params must be MujocoPlantParams"):
        make_plant("mujoco", get_plant_spec("single-track").params_class())


def test_driver_pass_through_sends_the_driver_to_the_actuators():
    from controller.vehicle import VehicleParams

    c = DriverPassThrough(VehicleParams(), 0.01)
    out = c.step(0.0, np.array([15.0, 0.0, 0.0]), DriverInput(1.0, 30.0, 1.2, 40.0))
    assert (out.steer_wheel_rad, out.throttle_pct) == (1.0, 30.0)
    assert out.road_wheel_angle_cmd_rad == pytest.approx(0.048 * 1.2)
    assert out.throttle_cmd_pct == 40.0 and not out.active


def test_list_plants_shows_capabilities_and_perturbations(capsys):
    assert cli.main(["list", "--plants"]) == 0
    out = capsys.readouterr().out
    assert "mujoco" in out and "capabilities: mjcf_geometry, wheel_data" in out
    assert "friction_step" in out and "steering_delay_s" in out
    assert "does not model (refused): front_friction_scale, rear_friction_scale" in out


def test_every_package_folder_is_in_the_explicit_package_list():
    # pyproject lists its packages (two data packages live outside drift_testbed/): a new
    # subpackage left out of the list would be missing from `pip install .` and wheels
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for top in ("controller", "drift_testbed") for p in (ROOT / top).rglob("__init__.py")}
    assert found <= listed


# --- what a plant models: one declaration, the fields derived from it ----------------------

@pytest.fixture
def with_plants(monkeypatch):
    """Register extra PlantSpecs in this process (as an installed plug-in would be)."""

    def register(*specs):
        group = registry.plant_group()
        extended = dataclasses.replace(group, loaded={**group.loaded,
                                                      **{s.name: s for s in specs}})
        monkeypatch.setattr(registry, "plant_group", lambda: extended)

    return register


def _scenario_on(plant: str, **fields) -> dict:
    data = read_scenario_file(SHORT)
    data["plant"] = {"type": plant, **fields}
    return data


def _shared_modelled(spec) -> list[str]:
    return [f for f in spec.modelled_fields() if f in common_fields()]


def _without(spec, field: str):
    """The same plant declaring everything but what sets `field`."""
    perturbations = tuple(p for p in spec.perturbations
                          if spec.supported_perturbations()[getattr(p, "name", p)].key != field)
    caps = spec.capabilities
    if field in FRICTION_STEP_FIELDS:
        caps = dataclasses.replace(caps, friction_step=False)
    cls = type(f"{spec.plant_class.__name__}Less", (spec.plant_class,), {"capabilities": caps})
    return dataclasses.replace(spec, name=f"{spec.name}-less", plant_class=cls,
                               perturbations=perturbations)


@pytest.mark.parametrize("spec", [*registered_plant_specs(), example_plant_spec()],
                         ids=lambda s: s.name)
def test_a_plant_field_is_accepted_exactly_when_the_plant_models_it(spec, with_plants):
    """For every built-in plant and the example: each shared field it models is taken;
    declared away, the same field is refused in one line naming plant and field."""
    values = {"friction_step_time_s": 5.0, "friction_step_scale": 0.8}
    for field in _shared_modelled(spec):
        value = values.get(field, 0.01 if field.startswith(("noise", "latency", "cog"))
                           else 0.95)
        extra = {"friction_step_time_s": 5.0} if field == "friction_step_scale" else {}
        less = _without(spec, field)
        with_plants(spec, less)
        sc = scenario_from_dict(_scenario_on(spec.name, **extra, **{field: value}), "s.toml")
        assert getattr(sc.plant, field) == pytest.approx(value)
        assert field not in less.modelled_fields()
        with pytest.raises(ConfigError) as err:
            scenario_from_dict(_scenario_on(less.name, **{field: value}), "s.toml")
        assert str(err.value).startswith(f"s.toml: plant.{field}: plant {less.name!r} does "
                                         f"not model {field} ")
        # built directly (Python, a replay), a value other than the default is refused too
        refused = "friction_step_time_s" if extra else field
        with pytest.raises(ConfigError, match=f"does not model {refused}"):
            less.build(less.params_class(**extra, **{field: value}))
        less.build(less.params_class())


def test_the_example_refuses_the_field_it_does_not_model(with_plants, tmp_path, capsys):
    spec = example_plant_spec()
    with_plants(spec)
    with pytest.raises(ConfigError, match=r"^s.toml: plant.cog_shift_m: plant 'toy-bicycle' "
                                          r"does not model cog_shift_m \(drift-testbed list"):
        scenario_from_dict(_scenario_on("toy-bicycle", cog_shift_m=0.05), "s.toml")
    # on the command line: one line, exit 2, nothing run or written
    out = tmp_path / "run"
    code = cli.main(["run", str(SHORT), "--plant", "toy-bicycle", "--set",
                     "plant.cog_shift_m=0.05", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert err.count("\n") == 1 and "plant 'toy-bicycle' does not model cog_shift_m" in err


def test_the_plant_switch_keeps_what_the_new_plant_models(with_plants):
    with_plants(example_plant_spec())
    notes = []
    sc = load(str(SHORT), ["plant.latency_s=0.01"], plant="commonroad", notes=notes)
    assert sc.plant.latency_s == 0.01
    data = read_scenario_file(SHORT)
    data["plant"].update(front_friction_scale=0.9, cog_shift_m=0.05, latency_s=0.01)
    on_cr, dropped = switch_plant(data, "commonroad")
    assert dropped == ["front_friction_scale", "model"]
    assert on_cr["plant"] == {"type": "commonroad", "cog_shift_m": 0.05, "latency_s": 0.01}
    on_toy, dropped = switch_plant(data, "toy-bicycle")
    assert dropped == ["cog_shift_m", "model"]
    assert on_toy["plant"] == {"type": "toy-bicycle", "front_friction_scale": 0.9,
                               "latency_s": 0.01}


def test_the_declaration_is_checked_at_registration():
    base = get_plant_spec("single-track")
    cls = type("NoStep", (base.plant_class,), {})
    with pytest.raises(ConfigError, match="perturbation 'wind' needs the field"):
        registry.check_spec(dataclasses.replace(base, perturbations=(
            Perturbation("wind", "wind_mps", "m/s", 0.0, (0.0, 5.0), "side wind"),)))
    with pytest.raises(ConfigError, match="unknown perturbation 'rain'"):
        registry.check_spec(dataclasses.replace(base, perturbations=("rain",)))

    @dataclasses.dataclass(frozen=True)
    class Own:
        timestep_s: float = 0.001

    with pytest.raises(ConfigError, match="capability friction_step needs the fields "
                                          "friction_step_time_s, friction_step_scale"):
        registry.check_spec(dataclasses.replace(base, plant_class=cls, params_class=Own,
                                                perturbations=()))


# --- one broken plug-in breaks nothing else -------------------------------------------------

class _FakeDist:
    name = "broken_car"


def _with_fake_entry_points(monkeypatch, *extra):
    real = importlib.metadata.entry_points

    def entry_points_with_extra(group=None, **kw):
        found = list(real(group=group, **kw))
        return found + [e for e in extra if e.group == group]

    monkeypatch.setattr(entry_points.importlib.metadata, "entry_points",
                        entry_points_with_extra)


def _entry_point(name: str, value: str, group: str = "drift_testbed.plants"):
    ep = importlib.metadata.EntryPoint(name, value, group)
    try:
        object.__setattr__(ep, "dist", _FakeDist())
    except AttributeError:  # older EntryPoint: no dist, shown as unknown
        pass
    return ep


def test_a_broken_entry_point_is_left_out_and_named(monkeypatch, capsys):
    _with_fake_entry_points(
        monkeypatch,
        _entry_point("broken-import", "a_module_that_is_not_installed:SPEC"),
        _entry_point("not-a-spec", "math:pi"),
        _entry_point("wrong-name", "drift_testbed.plants.single_track:SPEC"))
    group = entry_points.load_group("drift_testbed.plants", PlantSpec, "plant",
                                    check=registry.check_spec)
    assert set(group.broken) == {"broken-import", "not-a-spec", "wrong-name"}
    assert set(builtin_plant_names()) <= set(group.loaded)
    assert "ModuleNotFoundError: No module named 'a_module_that_is_not_installed'" in (
        group.broken["broken-import"].error)
    assert "expected a PlantSpec named 'not-a-spec', got float" in group.broken[
        "not-a-spec"].error
    # selecting it: one line naming it and its error
    with pytest.raises(ConfigError) as err:
        group.get("broken-import")
    assert str(err.value) == (
        "plant plug-in 'broken-import' (a_module_that_is_not_installed:SPEC, from broken-car)"
        " failed to load: ModuleNotFoundError: No module named "
        "'a_module_that_is_not_installed'")
    assert capsys.readouterr().err == ""
    # every other plant works, after one warning line per broken plug-in
    assert group.get("single-track") is get_plant_spec("single-track")
    warned = capsys.readouterr().err.splitlines()
    assert len(warned) == 3 and all(w.startswith("drift-testbed: warning: plant plug-in '")
                                    for w in warned)
    group.get("mujoco")
    assert capsys.readouterr().err == ""  # once per process


def test_list_shows_a_broken_plug_in(monkeypatch, capsys):
    group = registry.plant_group()
    broken = entry_points.BrokenEntryPoint("broken-car", "broken_car:SPEC", "broken-car",
                                           "ImportError: no wheels")
    monkeypatch.setattr(registry, "plant_group", lambda: dataclasses.replace(
        group, broken={"broken-car": broken}))
    assert cli.main(["list", "--plants"]) == 0
    out = capsys.readouterr().out
    assert ("broken-car     BROKEN: plant plug-in 'broken-car' (broken_car:SPEC, from "
            "broken-car) failed to load: ImportError: no wheels") in out
    assert "mujoco" in out


def test_run_with_a_broken_plant_is_one_line_and_exit_2(monkeypatch, capsys, tmp_path):
    group = registry.plant_group()
    broken = entry_points.BrokenEntryPoint("broken-car", "broken_car:SPEC", None,
                                           "ImportError: no wheels")
    monkeypatch.setattr(registry, "plant_group", lambda: dataclasses.replace(
        group, broken={"broken-car": broken}))
    code = cli.main(["run", str(SHORT), "--plant", "broken-car", "--out", str(tmp_path / "r"),
                     "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "plant plug-in 'broken-car' (broken_car:SPEC) failed to load: ImportError" in err
