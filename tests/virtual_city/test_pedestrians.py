"""People on the sidewalks (``world.pedestrian_density``, class ``person``); its keys: test_neutral_options.py."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.models.vertical import PRIOR_CLASSES
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city import world as W
from fcndepth.virtual_city.props import PERSON_HEIGHT_M, _person, _Road
from tests.virtual_city.helpers import kitti_k, level_pose, renderer

CITY = W.WorldConfig(size_m=200.0)


def _people(world: W.World) -> dict[int, torch.Tensor]:
    """Return the primitive indices of each person of ``world``, by instance."""
    p = world.prims
    on = (p.class_id == C.PERSON).nonzero().squeeze(1)
    out: dict[int, list[int]] = {}
    for i in on.tolist():
        out.setdefault(int(p.instance[i]), []).append(i)
    return {k: torch.tensor(v) for k, v in out.items()}


def _sidewalk_offset(roads: W.RoadGrid, x: float, y: float) -> float | None:
    """Return how far inside a sidewalk (x, y) lies, from the kerb (the road's half width), from the grid alone;
    None off every sidewalk."""
    for centres, halves, walks, coord in ((roads.x_m, roads.x_half_m, roads.x_sidewalk_m, x),
                                          (roads.y_m, roads.y_half_m, roads.y_sidewalk_m, y)):
        inward = np.abs(coord - centres) - halves
        hit = (inward >= 0) & (inward <= walks)
        if hit.any():
            return float(inward[np.flatnonzero(hit)[0]])
    return None


class TestPedestrians:
    def test_off_draws_nothing(self):
        plain = W.generate_world(7, CITY)
        off = W.generate_world(7, replace(CITY, pedestrian_density=0.0))
        assert torch.equal(plain.prims.center, off.prims.center) and not _people(off)

    def test_the_rest_of_the_city_is_the_same(self):
        plain = W.generate_world(5, CITY)
        busy = W.generate_world(5, replace(CITY, pedestrian_density=0.3))
        keep = busy.prims.instance <= int(plain.prims.instance.max())
        assert int((~keep).sum()) > 30
        assert bool((busy.prims.class_id[~keep] == C.PERSON).all())
        for name in ("center", "half", "yaw", "class_id", "instance", "color"):
            assert torch.equal(getattr(busy.prims, name)[keep], getattr(plain.prims, name)), name

    def test_each_person_stands_upright_on_a_sidewalk(self):
        busy = W.generate_world(5, replace(CITY, pedestrian_density=0.5))
        p = busy.prims
        people = _people(busy)
        assert len(people) > 30
        for ids in people.values():
            assert len(ids) == 3  # legs, torso, head
            c, h = p.center[ids].double(), p.half[ids].double()
            bottom, top = float((c[:, 2] - h[:, 2]).min()), float((c[:, 2] + h[:, 2]).max())
            assert bottom == pytest.approx(0.0, abs=1e-5)
            assert PERSON_HEIGHT_M[0] - 1e-4 <= top <= PERSON_HEIGHT_M[1] + 1e-4
            # One upright column: every part centred on the same point of the ground.
            assert float((c[:, :2] - c[0, :2]).abs().max()) < 1e-4
            inward = _sidewalk_offset(busy.roads, float(c[0, 0]), float(c[0, 1]))
            assert inward is not None and inward >= 0.4 - 1e-3
            assert float(h[:, :2].max()) < 0.35  # thinner than a pole's reach

    def test_person_is_an_obstacle_not_the_prior(self):
        assert C.class_name(C.PERSON) == "person" and len(C.CLASS_COLORS) == C.NUM_CLASSES
        assert C.PERSON in C.OBSTACLE_CLASSES and C.PERSON not in PRIOR_CLASSES

    def test_a_rendered_person_at_its_distance_and_height(self):
        # A person 8 m ahead of a level camera 1.65 m above the road: the class, the depth of its front faces and
        # the rows of its feet and head, projected by hand with K.
        prims = W.PrimitiveList()
        road = _Road(False, 0.0, 6.0, 3.0, [])
        _person(prims, np.random.default_rng(4), road, 8.0, 0.0)
        frozen = prims.freeze()
        c, h = frozen.center.double(), frozen.half.double()
        top = float((c[:, 2] + h[:, 2]).max())
        world = W.World(seed=0, config=W.WorldConfig(), prims=frozen,
                        roads=W.make_road_grid(np.random.default_rng(0), W.WorldConfig()))
        K = kitti_k(96, 320)
        frame = renderer(world, 96, 320).render(K, level_pose(0.0, 1.0e-3, 1.65, 0.0))
        on = frame.class_id == C.PERSON
        assert int(on.sum()) > 40
        depth = frame.depth[on].double()
        # The legs' and torso's front faces lie 0.08-0.3 m before the centre (a yawed box a little more).
        assert float(depth.min()) > 7.55 and float(depth.max()) < 8.25
        rows = on.nonzero()[:, 0].double()
        f, cy = float(K[1, 1]), float(K[1, 2])
        feet = cy + f * 1.65 / float(depth.median()) - 0.5
        head = cy - f * (top - 1.65) / float(depth.median()) - 0.5
        assert float(rows.max()) == pytest.approx(feet, abs=1.5)
        assert float(rows.min()) == pytest.approx(head, abs=1.5)
        assert bool((frame.instance_id[on] == frame.instance_id[on][0]).all())

    def test_bad_density_names_the_option(self):
        with pytest.raises(ConfigError, match="world.pedestrian_density"):
            W.WorldConfig(pedestrian_density=-0.1)
