"""Every registered plant keeps the Plant contract (drift_testbed.plants.contract): the
same checks a plug-in plant's author can run on theirs."""

from __future__ import annotations

import dataclasses

import pytest

from drift_testbed.plants.contract import CHECKS
from drift_testbed.plants.registry import get_plant_spec, plant_names


@pytest.mark.parametrize("check", CHECKS, ids=lambda c: c.__name__)
@pytest.mark.parametrize("name", plant_names())
def test_plant_keeps_the_contract(name, check, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    check(get_plant_spec(name))


def test_a_broken_plant_fails_the_contract_with_a_sentence():
    """The checks can fail: a plant whose reset ignores the requested speed."""
    spec = get_plant_spec("single-track")
    cls = spec.plant_class

    class Broken(cls):
        def reset(self, state):
            super().reset(type(state)(speed_mps=state.speed_mps + 1.0))

    broken = dataclasses.replace(spec, name="broken", plant_class=Broken)
    with pytest.raises(AssertionError, match="broken: reset to"):
        CHECKS[0](broken)
