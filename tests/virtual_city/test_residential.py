"""Residential districts: a share of the sequences built from ``world`` with the ``residential`` options on top."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.checkpoint import config_hash
from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.sequence import plan_sequence

HOUSES = {"building_height_m": [6.0, 30.0], "lanes_per_direction": [1, 1], "sidewalk_m": [1.5, 3.0],
          "block_m": [30.0, 70.0]}


def _building_heights(world) -> np.ndarray:
    """Return the heights (m) of the world's building boxes: twice their half extent along z."""
    prims = world.prims
    return 2.0 * prims.half[prims.class_id == C.BUILDING, 2].numpy()


class TestResidential:
    def test_off_keeps_the_keys_and_the_plans(self):
        plain = GeneratorConfig(sequences={"train": 3})
        off = GeneratorConfig(sequences={"train": 3}, residential_fraction=0.0, residential=HOUSES)
        assert off.key() == plain.key() and "residential" not in off.to_dict()
        mixed_set = GeneratorConfig(sequences={"train": 3}, residential_fraction=0.5, residential=HOUSES)
        assert mixed_set.key() != plain.key()
        run = {"data": {"height": 128, "world": {"block_m": [45, 95]}}}
        neutral = {"data": {**run["data"], "residential_fraction": 0.0, "residential": HOUSES}}
        mixed = {"data": {**run["data"], "residential_fraction": 0.5, "residential": HOUSES}}
        assert config_hash(neutral) == config_hash(run) != config_hash(mixed)
        a, b = plan_sequence(plain, "train", 1), plan_sequence(off, "train", 1)
        assert not b.residential and torch.equal(a.world.prims.center, b.world.prims.center)
        assert "residential" not in b.metadata(off)

    def test_share_and_own_stream(self):
        cfg = GeneratorConfig(sequences={"train": 400}, residential_fraction=0.3, residential=HOUSES)
        drawn = np.array([cfg.is_residential("train", i) for i in range(400)])
        # Binomial(400, 0.3): sd 9.2 sequences; 5 sd either side.
        assert 74 <= drawn.sum() <= 166
        assert drawn.tolist() == [cfg.is_residential("train", i) for i in range(400)]
        # A residential sequence keeps the plain set's city seed and light (drawn before the trajectory, which
        # follows the other streets).
        index = int(np.flatnonzero(drawn)[0])
        plain = GeneratorConfig(sequences={"train": 400})
        a, b = plan_sequence(plain, "train", index), plan_sequence(cfg, "train", index)
        assert b.residential and b.metadata(cfg)["residential"] is True
        assert a.world.seed == b.world.seed and a.lighting.to_dict() == b.lighting.to_dict()
        assert not a.residential

    def test_residential_city_has_the_options(self):
        cfg = GeneratorConfig(sequences={"train": 2}, residential_fraction=1.0, residential=HOUSES,
                              world={"parked_car_density": 0.2})
        world_cfg = cfg.residential_world()
        assert world_cfg.building_height_m == (6.0, 30.0) and world_cfg.lanes_per_direction == (1, 1)
        assert world_cfg.parked_car_density == 0.2  # the world's own options stay
        plan, plain = plan_sequence(cfg, "train", 0), plan_sequence(GeneratorConfig(sequences={"train": 2}), "train", 0)
        assert plan.residential and plan.world.config == world_cfg
        # Lower houses: the median building is lower than the default city's (12 m median, 60 m cap).
        assert np.median(_building_heights(plan.world)) < np.median(_building_heights(plain.world))
        assert _building_heights(plan.world).max() <= 30.0 + 1e-4
        assert (plan.world.roads.x_lanes == 1).all() and (plan.world.roads.y_lanes == 1).all()

    def test_bad_options_name_residential(self):
        with pytest.raises(ConfigError, match=r"residential: unknown option\(s\) \['floors'\]"):
            GeneratorConfig(residential={"floors": 2})
        with pytest.raises(ConfigError, match="residential: world.block_m"):
            GeneratorConfig(residential={"block_m": [5.0, 10.0]})
        with pytest.raises(ConfigError, match="residential_fraction"):
            GeneratorConfig(residential_fraction=1.5)
