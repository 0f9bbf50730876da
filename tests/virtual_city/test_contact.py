"""Where objects meet the road: the ground's ambient occlusion (data.ambient_occlusion) and the parked cars' wheels
(data.world.car_wheels)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city import world as W
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.props import WHEEL_HALF_WIDTH_M, WHEEL_INSET_M, WHEEL_RADIUS_M
from fcndepth.virtual_city.render import AmbientOcclusionMap
from fcndepth.virtual_city.sequence import make_renderer, plan_sequence

from .helpers import kitti_k, level_pose, renderer, scene


def monte_carlo_hidden(point: np.ndarray, center, half, n: int = 40000) -> float:
    """Return the share of cosine-weighted sky directions from ``point`` that hit the axis-aligned box (slab test)."""
    rng = np.random.default_rng(0)
    u1, u2 = rng.random(n), rng.random(n)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    dirs = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)], 1)
    lo, hi = np.asarray(center) - np.asarray(half), np.asarray(center) + np.asarray(half)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - point) / dirs, (hi - point) / dirs
    t_in = np.nanmax(np.minimum(t1, t2), axis=1)
    t_out = np.nanmin(np.maximum(t1, t2), axis=1)
    return float((t_out >= np.maximum(t_in, 0)).mean())


# (box centre, half extents, ground points (x, y)): a car body 0.25 m above the road, a 3 m wall, a pole, a building.
CASES = [
    ((0.0, 0.0, 0.6), (2.2, 0.9, 0.35), [(0.0, 0.0), (0.0, 0.45), (1.0, 0.6), (0.0, 1.2), (0.0, 1.9), (2.7, 0.0)]),
    ((0.0, 0.0, 1.5), (20.0, 0.1, 1.5), [(0.0, 0.6), (0.0, 2.1), (0.0, 4.1)]),
    ((0.0, 0.0, 3.0), (0.1, 0.1, 3.0), [(0.0, 0.6), (0.6, 0.6)]),
    ((0.0, 0.0, 10.0), (15.0, 15.0, 10.0), [(0.0, 15.5), (0.0, 17.0), (15.5, 15.5)]),
]


class TestAmbientOcclusion:
    @pytest.mark.parametrize("center,half,points", CASES)
    def test_hidden_sky_against_monte_carlo(self, center, half, points):
        # The map's view-factor model against rays cast into the cosine-weighted sky (numpy, independent).
        world = scene(lambda prims: prims.box(center, half, C.CAR, W.CAR_PAINT, (0.5, 0.5, 0.5)))
        ao = AmbientOcclusionMap(world, (-30.0, 30.0, -30.0, 30.0), 0.05, torch.device("cpu"))
        for x, y in points:
            model = 1.0 - float(ao.ambient(torch.tensor([[x, y, 0.0]]))[0])
            truth = monte_carlo_hidden(np.array([x, y, 1e-4]), center, half)
            assert model == pytest.approx(truth, abs=0.08), (center, half, (x, y))

    def test_yaw_turns_the_footprint(self):
        # A car turned by 45 degrees: 1.5 m from its centre along its long axis the road is dark (under the body),
        # 1.5 m along the other diagonal it is open (beyond its side).
        world = scene(lambda prims: prims.box((0.0, 0.0, 0.6), (2.2, 0.9, 0.35), C.CAR, W.CAR_PAINT,
                                              (0.5, 0.5, 0.5), yaw=np.pi / 4))
        ao = AmbientOcclusionMap(world, (-10.0, 10.0, -10.0, 10.0), 0.05, torch.device("cpu"))
        r = 1.5 / np.sqrt(2)
        under, beside = ao.ambient(torch.tensor([[r, r, 0.0], [r, -r, 0.0]]))
        assert float(under) < 0.2 < 0.7 < float(beside)

    def test_high_objects_and_far_ground_are_left_open(self):
        # A tree crown (an ellipsoid) and a sign 3 m up hide nothing here; the road 20 m from a 1 m box is open.
        def add(prims):
            prims.ellipsoid((0.0, 0.0, 4.0), (2.0, 2.0, 2.0), C.TREE, W.FOLIAGE, (0.2, 0.5, 0.2))
            prims.box((10.0, 0.0, 3.5), (1.0, 0.1, 0.5), C.OVERHEAD, W.SIGN, (0.1, 0.3, 0.2))
            prims.box((-10.0, 0.0, 0.5), (0.5, 0.5, 0.5), C.WALL, W.CONCRETE, (0.6, 0.6, 0.6))
        ao = AmbientOcclusionMap(scene(add), (-40.0, 40.0, -40.0, 40.0), 0.2, torch.device("cpu"))
        open_sky = ao.ambient(torch.tensor([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [-10.0, 20.0, 0.0], [99.0, 0.0, 0.0]]))
        assert torch.equal(open_sky, torch.ones(4))

    def test_render_darkens_only_the_ground(self):
        # A parked car 8 m ahead: with the map, ground pixels are never brighter, those under and beside the car are
        # darker, and objects, sky, depth and classes are unchanged.
        world = scene(lambda prims: prims.box((8.0, 1.5, 0.6), (2.2, 0.9, 0.35), C.CAR, W.CAR_PAINT,
                                              (0.8, 0.1, 0.1)))
        plain = renderer(world, 96, 320)
        occluded = renderer(world, 96, 320)
        occluded.build_ambient_occlusion((-20.0, 40.0, -20.0, 20.0))
        K, T = kitti_k(96, 320), level_pose(z=1.2)
        a, b = plain.render(K, T), occluded.render(K, T)
        assert torch.equal(a.depth, b.depth) and torch.equal(a.class_id, b.class_id)
        ground = torch.isin(a.class_id, torch.tensor([C.GROUND, C.ROAD, C.SIDEWALK]))
        assert torch.equal(a.rgb[~ground], b.rgb[~ground])
        assert bool((b.rgb[ground] <= a.rgb[ground] + 1e-6).all())
        darker = (b.rgb.sum(-1) < a.rgb.sum(-1) - 1e-3) & ground
        assert int(darker.sum()) > 20
        # The darkened pixels are near the car: within its reach, 3 × its 0.95 m top from the footprint.
        rows = darker.nonzero()[:, 0]
        assert float(a.depth[darker].max()) < 8.0 + 2.2 + 3 * 0.95 + 0.5 and int(rows.min()) > 96 * 0.47


class TestWheels:
    def test_wheels_are_added_to_each_car_and_change_nothing_else(self):
        cfg = W.WorldConfig(size_m=200.0)
        plain = W.generate_world(5, cfg)
        wheeled = W.generate_world(5, replace(cfg, car_wheels=True))
        n_cars = len(torch.unique(plain.prims.instance[plain.prims.class_id == C.CAR]))
        wheels = (wheeled.prims.kind == W.ELLIPSOID) & (wheeled.prims.class_id == C.CAR)
        assert n_cars > 10 and int(wheels.sum()) == 4 * n_cars
        keep = ~wheels
        for name in ("center", "half", "yaw", "class_id", "instance", "color"):
            assert torch.equal(getattr(wheeled.prims, name)[keep], getattr(plain.prims, name)), name

    def test_wheels_sit_under_their_body_on_roads_along_x_and_y(self):
        world = W.generate_world(5, W.WorldConfig(size_m=200.0, car_wheels=True))
        p = world.prims
        bodies = ((p.kind == W.BOX) & (p.class_id == C.CAR) & (p.material == W.CAR_PAINT)).nonzero().squeeze(1)
        yaws = set()
        for i in bodies.tolist():
            wheels = ((p.instance == p.instance[i]) & (p.kind == W.ELLIPSOID)).nonzero().squeeze(1)
            c, s = float(torch.cos(p.yaw[i])), float(torch.sin(p.yaw[i]))
            offset = (p.center[wheels] - p.center[i]).double().numpy()
            # Into the body's own axes: u along its length, v across.
            u, v = c * offset[:, 0] + s * offset[:, 1], -s * offset[:, 0] + c * offset[:, 1]
            hx, hy = float(p.half[i, 0]), float(p.half[i, 1])
            np.testing.assert_allclose(np.sort(np.abs(u)), hx - WHEEL_INSET_M, atol=1e-4)
            np.testing.assert_allclose(np.abs(v), hy - WHEEL_HALF_WIDTH_M - 0.01, atol=1e-4)
            assert sorted(np.sign(u) * 2 + np.sign(v)) == [-3, -1, 1, 3]
            np.testing.assert_allclose(p.center[wheels, 2].numpy(), WHEEL_RADIUS_M, atol=1e-6)
            np.testing.assert_allclose(p.yaw[wheels].numpy(), float(p.yaw[i]), atol=1e-6)
            yaws.add(round(abs(np.sin(float(p.yaw[i])))))
        assert yaws == {0, 1}  # cars on roads along x and along y


class TestAmbientMap:
    def test_sequence_renderer_builds_the_map_only_when_asked(self):
        cfg = GeneratorConfig(height=16, width=48, sequences={"train": 1}, drone_fraction=0.0,
                              world={"size_m": 200.0})
        plan = plan_sequence(cfg, "train", 0)
        assert make_renderer(cfg, plan).ambient_map is None
        assert make_renderer(replace(cfg, ambient_occlusion=True), plan).ambient_map is not None
