"""The city options added after sets were rendered: at their neutral value they leave the dataset key and a run's
config hash as they were (``fcndepth.virtual_city.neutral``), and any other value changes both."""

from __future__ import annotations

import pytest

from fcndepth.checkpoint import config_hash
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.neutral import NEUTRAL_WORLD

# A value of each option that changes the city.
BUSY = {"closed_street_fraction": 0.25, "approach_fraction": 0.25, "car_wheels": True, "lane_car_density": 0.1,
        "pedestrian_density": 0.2}


def test_every_neutral_world_option_has_a_busy_value():
    assert set(BUSY) == set(NEUTRAL_WORLD)


@pytest.mark.parametrize("option", sorted(BUSY))
def test_neutral_value_keeps_the_keys_and_another_changes_them(option):
    neutral, busy = NEUTRAL_WORLD[option], BUSY[option]
    assert option not in GeneratorConfig().to_dict()["world"]
    assert GeneratorConfig(world={option: neutral}).key() == GeneratorConfig().key()
    assert GeneratorConfig(world={option: busy}).key() != GeneratorConfig().key()
    run = {"data": {"world": {"block_m": [45, 95]}}}
    assert config_hash({"data": {"world": {"block_m": [45, 95], option: neutral}}}) == config_hash(run)
    assert config_hash({"data": {"world": {"block_m": [45, 95], option: busy}}}) != config_hash(run)
