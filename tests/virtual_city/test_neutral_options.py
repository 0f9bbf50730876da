"""The city options added after sets were rendered: at their neutral value they leave the dataset key and a run's
config hash as they were (``fcndepth.virtual_city.neutral``), and any other value changes both."""

from __future__ import annotations

import pytest

from fcndepth.checkpoint import config_hash
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.neutral import NEUTRAL_GENERATOR, NEUTRAL_WORLD

# A value of each option that changes the city (``data.world.*``) or the rendering (``data.*``).
BUSY_WORLD = {"closed_street_fraction": 0.25, "approach_fraction": 0.25, "car_wheels": True,
              "lane_car_density": 0.1, "pedestrian_density": 0.2}
BUSY_GENERATOR = {"ambient_occlusion": True, "canopy_shadow_fraction": 0.5}
RUN = {"model": {}, "trainer": {}, "data": {"height": 128, "world": {"block_m": [45, 95]}}}


def _run_with(data: dict) -> dict:
    """Return :data:`RUN` with ``data`` merged into its data node (and ``world`` into its world node)."""
    world = {**RUN["data"]["world"], **data.get("world", {})}
    return {**RUN, "data": {**RUN["data"], **data, "world": world}}


def test_every_neutral_option_has_a_busy_value():
    assert set(BUSY_WORLD) == set(NEUTRAL_WORLD) and set(BUSY_GENERATOR) == set(NEUTRAL_GENERATOR)


@pytest.mark.parametrize("option", sorted(BUSY_WORLD))
def test_neutral_world_value_keeps_the_keys_and_another_changes_them(option):
    neutral, busy = NEUTRAL_WORLD[option], BUSY_WORLD[option]
    assert option not in GeneratorConfig().to_dict()["world"]
    assert GeneratorConfig(world={option: neutral}).key() == GeneratorConfig().key()
    assert GeneratorConfig(world={option: busy}).key() != GeneratorConfig().key()
    assert config_hash(_run_with({"world": {option: neutral}})) == config_hash(RUN)
    assert config_hash(_run_with({"world": {option: busy}})) != config_hash(RUN)


@pytest.mark.parametrize("option", sorted(BUSY_GENERATOR))
def test_neutral_generator_value_keeps_the_keys_and_another_changes_them(option):
    neutral, busy = NEUTRAL_GENERATOR[option], BUSY_GENERATOR[option]
    assert option not in GeneratorConfig().to_dict()
    assert GeneratorConfig(**{option: neutral}).key() == GeneratorConfig().key()
    assert GeneratorConfig(**{option: busy}).key() != GeneratorConfig().key()
    assert config_hash(_run_with({option: neutral})) == config_hash(RUN)
    assert config_hash(_run_with({option: busy})) != config_hash(RUN)


def test_all_neutral_values_at_once_keep_the_keys():
    world, generator = dict(NEUTRAL_WORLD), dict(NEUTRAL_GENERATOR)
    assert GeneratorConfig(world=world, **generator).key() == GeneratorConfig().key()
    assert config_hash(_run_with({**generator, "world": world})) == config_hash(RUN)
