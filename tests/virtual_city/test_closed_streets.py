"""Closed streets (a building across the road) and the car sequences that drive towards one."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.trajectory import collides, sample_trajectory
from fcndepth.virtual_city.world import WorldConfig, generate_world, road_segments
from tests.virtual_city.helpers import kitti_k, renderer

CLOSED = WorldConfig(closed_street_fraction=1.0, approach_fraction=1.0)


def _closure_box(world, closure):
    """Return (x0, x1, y0, y1) of a closure, from the road grid (independently of the generator's boxes)."""
    roads = world.roads
    if closure.along_y:
        c, h, w = roads.x_m[closure.road], roads.x_half_m[closure.road], roads.x_sidewalk_m[closure.road]
        return c - h - w, c + h + w, closure.lo, closure.hi
    c, h, w = roads.y_m[closure.road], roads.y_half_m[closure.road], roads.y_sidewalk_m[closure.road]
    return closure.lo, closure.hi, c - h - w, c + h + w


class TestClosedStreets:
    def test_off_draws_nothing(self):
        plain = generate_world(7)
        off = generate_world(7, WorldConfig(closed_street_fraction=0.0, approach_fraction=0.3))
        assert off.closures == () and torch.equal(plain.prims.center, off.prims.center)
        # The option's dataset key and run hash: test_neutral_options.py.

    def test_every_long_segment_closed_kerb_to_kerb(self):
        world = generate_world(3, CLOSED)
        roads = world.roads
        expected = sum(hi - lo >= 30.0 for along_y, n in ((True, len(roads.x_m)), (False, len(roads.y_m)))
                       for _ in range(n) for lo, hi in road_segments(roads, along_y))
        assert len(world.closures) == expected > 0
        for b in world.closures:
            x0, x1, y0, y1 = _closure_box(world, b)
            assert 8.0 <= b.hi - b.lo <= 20.0
            # Points on the road's centre line 1 m up: inside the building over the closed stretch, free 0.5 m
            # before and after it (nothing else stands in a lane at that height).
            centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
            axis = 1 if b.along_y else 0
            pts = []
            for a in (b.lo + 0.3, (b.lo + b.hi) / 2, b.hi - 0.3, b.lo - 0.5, b.hi + 0.5):
                p = centre.copy()
                p[axis] = a
                pts.append((p[0], p[1], 1.0))
            inside = world.prims.contains(torch.tensor(pts, dtype=torch.float32)).tolist()
            assert inside == [True, True, True, False, False], b
            # ... and at both kerbs and sidewalk edges.
            edge = [(x0 + 0.1, (y0 + y1) / 2, 1.0), (x1 - 0.1, (y0 + y1) / 2, 1.0),
                    ((x0 + x1) / 2, y0 + 0.1, 1.0), ((x0 + x1) / 2, y1 - 0.1, 1.0)]
            assert world.prims.contains(torch.tensor(edge, dtype=torch.float32)).all()

    def test_no_street_furniture_inside_a_closure(self):
        world = generate_world(4, CLOSED)
        prims = world.prims
        street = (prims.class_id == C.CAR) | (prims.class_id == C.POLE) | (prims.class_id == C.TREE)
        xy = prims.center[street, :2].numpy()
        for b in world.closures:
            x0, x1, y0, y1 = _closure_box(world, b)
            inside = (xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1)
            assert not inside.any(), b

    def test_bad_fraction(self):
        with pytest.raises(ConfigError, match="world.closed_street_fraction"):
            WorldConfig(closed_street_fraction=-0.1)
        with pytest.raises(ConfigError, match="world.approach_fraction"):
            WorldConfig(approach_fraction=2.0)


class TestApproach:
    def test_ends_short_of_the_facade_and_sees_it(self):
        world = generate_world(5, CLOSED)
        rng = np.random.default_rng(0)
        duration = 2.0
        height, width = 32, 96
        K = kitti_k(height, width)
        ren = renderer(world, height, width)
        for _ in range(4):
            traj = sample_trajectory(rng, world, duration, drone=False)
            assert traj.kind == "car" and not collides(world, traj, duration, 0.4)
            end = traj.positions(np.array([duration]))[0]
            heading = np.array(traj.params["heading"])
            speed = traj.params["speed"] + traj.params["accel"] * np.linspace(0.0, duration, 11)
            assert (speed > 0.5).all() and 3.0 <= traj.params["speed"] <= 12.0
            # The nearest closure ahead on the car's own road, from the road grid.
            axis = 1 if heading[1] != 0 else 0
            sign = float(heading[axis])
            gaps = []
            for b in world.closures:
                x0, x1, y0, y1 = _closure_box(world, b)
                lo, hi = ((x0, x1), (y0, y1))[1 - axis]
                if b.along_y == (axis == 1) and lo <= end[1 - axis] <= hi:
                    face = b.lo if sign > 0 else b.hi
                    if sign * (face - end[axis]) > 0:
                        gaps.append(sign * (face - end[axis]))
            gap = min(gaps)
            assert 4.0 - 0.1 <= gap <= 30.0 + 0.1
            # The renderer puts the façade at that distance in the image centre of the last frame (camera z
            # along the heading; the car's yaw and pitch wobble are within a few degrees).
            frame = ren.render(K, torch.as_tensor(traj.pose(duration), dtype=torch.float32))
            centre = float(frame.depth[height // 2 - 3, width // 2])
            assert centre == pytest.approx(gap, rel=0.08)

    def test_plain_car_without_closures(self):
        world = generate_world(5, WorldConfig(approach_fraction=1.0))
        assert world.closures == ()
        traj = sample_trajectory(np.random.default_rng(0), world, 2.0, drone=False)
        assert 5.0 <= traj.params["speed"] <= 20.0
