"""A friction step: from [plant] friction_step_time_s on, every tyre's mu is x
friction_step_scale, on every built-in plant; before it the run is unchanged, reset
restores the road."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ConfigError
from drift_testbed.plants import PlanarState, builtin_plant_names, make_plant

BUILT_IN = builtin_plant_names()


def _turn(plant, seconds=2.0):
    """A 0.9 g turn at 20 m/s: at the limit, where mu matters on every tyre model."""
    plant.reset(PlanarState(speed_mps=20.0))
    out = []
    for _ in range(int(seconds / 0.01)):
        plant.apply(0.12, 20.0)
        plant.step(10)
        out.append(plant.measure())
    return np.array(out)


@pytest.mark.parametrize("name", BUILT_IN)
def test_friction_step_changes_the_road_at_its_time(name):
    from drift_testbed.plants import get_plant_spec

    params = get_plant_spec(name).params_class
    nominal = _turn(make_plant(name, params()))
    plant = make_plant(name, params(friction_step_time_s=1.0, friction_step_scale=0.7))
    stepped = _turn(plant)
    np.testing.assert_array_equal(stepped[:100], nominal[:100])  # unchanged before 1 s
    # less grip in a limit turn: less yaw rate or more sideslip within 1 s of the step
    assert np.abs(stepped[100:] - nominal[100:]).max() > 0.02
    again = _turn(plant)  # reset restores the original road, the step happens again
    np.testing.assert_array_equal(again, stepped)


def test_a_step_factor_needs_a_step_time():
    from drift_testbed.plants.single_track import SingleTrackPlantParams

    with pytest.raises(ConfigError, match="friction_step_scale: needs friction_step_time_s"):
        SingleTrackPlantParams(friction_step_scale=0.8)
    with pytest.raises(ConfigError, match="friction_step_time_s"):
        SingleTrackPlantParams(friction_step_time_s=-1.0, friction_step_scale=0.8)
