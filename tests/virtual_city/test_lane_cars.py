"""Cars standing in the driving lanes (``world.lane_car_density``) and the car paths that keep clear of them (the
option's keys: test_neutral_options.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city import world as W
from fcndepth.virtual_city.props import _Road, _slots
from fcndepth.virtual_city.trajectory import CLEAR_AHEAD_M, sample_trajectory

CITY = W.WorldConfig(size_m=200.0, lanes_per_direction=(1, 2))


def _lane_bodies(plain: W.World, busy: W.World) -> list[int]:
    """Return the indices of the lane cars' bodies: the cars of ``busy`` whose instances ``plain`` lacks."""
    p = busy.prims
    new = p.instance > int(plain.prims.instance.max())
    body = (p.kind == W.BOX) & (p.class_id == C.CAR) & (p.material == W.CAR_PAINT) & new
    return body.nonzero().squeeze(1).tolist()


def _road_of(roads: W.RoadGrid, x: float, y: float) -> tuple[bool, int, float, float]:
    """Return (along_y, index, across, along) of the road whose driving lanes hold (x, y), from the grid alone."""
    for along_y, centres, halves in ((True, roads.x_m, roads.x_half_m), (False, roads.y_m, roads.y_half_m)):
        across = (x if along_y else y) - centres
        inside = np.abs(across) < halves - roads.parking_width_m
        if inside.any():
            i = int(np.flatnonzero(inside)[0])
            return along_y, i, float(across[i]), (y if along_y else x)
    raise AssertionError(f"({x:.1f}, {y:.1f}) is in no driving lane")


class TestLaneCars:
    def test_off_draws_nothing(self):
        plain = W.generate_world(7, CITY)
        off = W.generate_world(7, replace(CITY, lane_car_density=0.0))
        assert torch.equal(plain.prims.center, off.prims.center) and torch.equal(plain.prims.yaw, off.prims.yaw)

    def test_the_rest_of_the_city_is_the_same(self):
        plain = W.generate_world(5, CITY)
        busy = W.generate_world(5, replace(CITY, lane_car_density=0.3))
        keep = busy.prims.instance <= int(plain.prims.instance.max())
        assert int((~keep).sum()) > 20
        for name in ("center", "half", "yaw", "class_id", "instance", "color"):
            assert torch.equal(getattr(busy.prims, name)[keep], getattr(plain.prims, name)), name

    def test_each_car_stands_in_a_lane_heading_its_way(self):
        plain = W.generate_world(5, CITY)
        busy = W.generate_world(5, replace(CITY, lane_car_density=1.0))
        roads, p = busy.roads, busy.prims
        bodies = _lane_bodies(plain, busy)
        assert len(bodies) > 40
        seen = set()
        for i in bodies:
            x, y = float(p.center[i, 0]), float(p.center[i, 1])
            along_y, road, across, along = _road_of(roads, x, y)
            # A lane centre: (k + 0.5) lane widths from the centre line, k below the road's lane count.
            k = abs(across) / roads.lane_width_m - 0.5
            lanes = (roads.x_lanes if along_y else roads.y_lanes)[road]
            assert abs(k - round(k)) < 1e-4 and 0 <= round(k) < lanes
            # Right-hand traffic: on a road along y the lane right of the centre line (x greater) heads +y; on one
            # along x, the lane with y smaller heads +x.
            yaw = float(p.yaw[i])
            heading = np.sin(yaw) if along_y else np.cos(yaw)
            expected = np.sign(across) if along_y else -np.sign(across)
            assert heading * expected > 0.99
            # Not in a crossing: 4 m clear of every crossing road's kerb-and-sidewalk extent.
            crossing_c, crossing_h, crossing_s = ((roads.y_m, roads.y_half_m, roads.y_sidewalk_m) if along_y
                                                  else (roads.x_m, roads.x_half_m, roads.x_sidewalk_m))
            assert (np.abs(along - crossing_c) >= crossing_h + crossing_s + 4.0 - 1e-4).all()
            seen.add((along_y, float(np.sign(across))))
        assert seen == {(True, 1.0), (True, -1.0), (False, 1.0), (False, -1.0)}

    def test_car_paths_end_clear_of_the_car_ahead(self):
        plain = W.generate_world(3, CITY)
        busy = W.generate_world(3, replace(CITY, lane_car_density=0.5))
        p = busy.prims
        bodies = _lane_bodies(plain, busy)
        rng = np.random.default_rng(0)
        duration = 2.0
        for _ in range(6):
            traj = sample_trajectory(rng, busy, duration, drone=False)
            end, before = traj.positions(np.array([duration, duration - 0.05]))
            axis = 0 if abs(end[0] - before[0]) > abs(end[1] - before[1]) else 1
            sign = float(np.sign(end[axis] - before[axis]))
            for i in bodies:
                c, half = p.center[i].double().numpy(), p.half[i].double().numpy()
                if abs(c[1 - axis] - end[1 - axis]) < half[1] + 0.4:  # in the path's lane
                    gap = sign * (c[axis] - end[axis]) - half[0]  # to the car's near end, along the path
                    assert gap < -half[0] * 2 or gap > CLEAR_AHEAD_M - 0.4 - 0.3

    def test_bad_density_names_the_option(self):
        with pytest.raises(ConfigError, match="world.lane_car_density"):
            W.WorldConfig(lane_car_density=1.5)


class TestSlots:
    """The slot walker that places parked cars, street trees and lane cars along a road."""

    def test_slots_against_a_replay_of_the_draws(self):
        # One crossing road at 0 (half extent 10 m incl. sidewalk) and a closed stretch 40-50 m; margin 4 m.
        road = _Road(True, 0.0, 6.0, 3.0, [(0.0, 10.0)], [(40.0, 50.0)])
        rng, ref = np.random.default_rng(3), np.random.default_rng(3)
        got = []
        for along in _slots(rng, road, -60.0, 60.0, 9.0, (6.0, 9.0), 4.0, 0.5):
            got.append(along)
            rng.random()  # a prop's own draw, between "taken?" and the stride
        want, along = [], -60.0 + ref.uniform(0, 9.0)
        while along < 60.0:
            clear = abs(along) >= 14.0 and not 36.0 < along < 54.0
            if clear and ref.random() < 0.5:
                want.append(along)
                ref.random()
            along += ref.uniform(6.0, 9.0)
        assert got == want and len(want) >= 3
        assert all(abs(a) >= 14.0 and not 36.0 < a < 54.0 for a in got)
        assert rng.random() == ref.random()  # the same number of draws, so later props see the same stream

    def test_every_clear_slot_is_taken_at_one_and_none_at_zero(self):
        road = _Road(False, 0.0, 6.0, 3.0, [])
        full = list(_slots(np.random.default_rng(0), road, 0.0, 100.0, 0.0, (5.0, 5.0), 1.0, 1.0))
        assert full == pytest.approx([5.0 * k for k in range(20)])
        assert list(_slots(np.random.default_rng(0), road, 0.0, 100.0, 0.0, (5.0, 5.0), 1.0, 0.0)) == []
