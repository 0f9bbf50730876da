"""World generation, trajectories, effects, noise, classes, the realism statistics (the tasks: tests/tasks/)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.effects import EffectsConfig, apply_camera, apply_haze, sample_effects
from fcndepth.virtual_city.noise import noise2
from fcndepth.virtual_city.realism import city_stats, depth_bin_names, kitti_stats, row_band_names
from fcndepth.virtual_city.source import VirtualCitySource
from fcndepth.virtual_city.trajectory import CAR_HEIGHT_M, collides, pose_from_angles, sample_trajectory
from fcndepth.virtual_city.world import WorldConfig, generate_world
from tests.conftest import shared_path


class TestWorld:
    def test_same_seed_same_city_other_seed_other_city(self):
        a, b, c = generate_world(5), generate_world(5), generate_world(6)
        assert torch.equal(a.prims.center, b.prims.center) and torch.equal(a.prims.color, b.prims.color)
        assert len(a.prims) != len(c.prims) or not torch.equal(a.prims.center, c.prims.center)

    def test_has_every_object_class_and_boxes_first(self):
        w = generate_world(1)
        present = set(w.prims.class_id.tolist())
        assert {C.BUILDING, C.POLE, C.TREE, C.CAR, C.OVERHEAD, C.WALL} <= present
        kinds = w.prims.kind
        assert (kinds[: w.prims.num_boxes] == 0).all() and (kinds[w.prims.num_boxes:] == 1).all()
        assert (w.prims.half > 0).all() and (w.prims.center[:, 2] - w.prims.half[:, 2] >= -1e-4).all()

    def test_bad_world_option(self):
        with pytest.raises(ConfigError, match="world.park_fraction"):
            WorldConfig(park_fraction=1.5)


class TestTrajectory:
    @pytest.mark.parametrize("drone", [False, True])
    def test_collision_free(self, drone):
        world = generate_world(2)
        rng = np.random.default_rng(0)
        for _ in range(3):
            traj = sample_trajectory(rng, world, 2.0, drone)
            assert not collides(world, traj, 2.0, 0.3)

    def test_car_speed_and_height(self):
        world = generate_world(3)
        traj = sample_trajectory(np.random.default_rng(1), world, 2.0, drone=False)
        pos = traj.positions(np.linspace(0, 2.0, 21))
        speed = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1) * 10
        assert (speed > 2.0).all() and (speed < 26.0).all()
        assert np.allclose(pos[:, 2], CAR_HEIGHT_M, atol=0.1)

    def test_pose_axes(self):
        T = pose_from_angles(np.array([1.0, 2.0, 3.0]), np.pi / 2, 0.0, 0.0)
        np.testing.assert_allclose(T[:3, 2], [0, 1, 0], atol=1e-12)  # optical axis along world +y
        np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # image down is world down
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        up = pose_from_angles(np.zeros(3), 0.0, 0.2, 0.0)
        assert up[2, 2] > 0  # positive pitch looks up


class TestEffects:
    def test_haze(self):
        rgb = torch.full((1, 3, 3), 0.2)
        horizon = torch.tensor([0.9, 0.9, 0.9])
        rng = torch.tensor([[0.0, 1e6, float("inf")]])
        out = apply_haze(rgb, rng, horizon, 500.0)
        assert torch.allclose(out[0, 0], rgb[0, 0]) and torch.allclose(out[0, 2], rgb[0, 2])
        assert torch.allclose(out[0, 1], horizon)

    def test_camera_gain_and_clip(self):
        rgb = torch.tensor([[[0.2, 0.3, 0.6]]])
        out = apply_camera(rgb, 1.0, (1.0, 1.0, 1.0), 0.0)
        assert torch.allclose(out, torch.tensor([[[0.4, 0.6, 1.0]]]))

    def test_none_is_identity_and_sampling_is_seeded(self):
        fx = sample_effects(np.random.default_rng(0), EffectsConfig.none())
        assert fx.haze_visibility_m is None and fx.motion_blur_exposure is None
        assert fx.log2_gain == 0.0 and fx.noise_std == 0.0 and fx.white_balance == (1.0, 1.0, 1.0)
        a = sample_effects(np.random.default_rng(4), EffectsConfig())
        b = sample_effects(np.random.default_rng(4), EffectsConfig())
        assert a == b

    def test_bad_effect(self):
        with pytest.raises(ConfigError, match="effects.noise_std"):
            EffectsConfig(noise_std=(0.1, 0.01))


class TestNoise:
    def test_range_and_smoothness(self):
        x = torch.linspace(-50, 50, 20001)
        n = noise2(x, torch.zeros_like(x), 1.0, 3)
        assert n.min() >= 0 and n.max() <= 1 and n.std() > 0.1
        assert (n[1:] - n[:-1]).abs().max() < 0.01  # continuous: 5 mm steps on 1 m features


class TestClasses:
    def test_names(self):
        assert C.class_name(C.SKY) == "sky" and len(C.CLASS_COLORS) == C.NUM_CLASSES
        with pytest.raises(ConfigError, match="class id 42 unknown"):
            C.class_name(42)


class TestRealism:
    def test_kitti_statistics(self):
        root = shared_path("kitti_object")
        stats = kitti_stats(root)
        # Every labelled frame of the shared sample is read (8 today; the sample has grown before).
        assert stats["frames"] == len(list((root / "image_2").glob("*.png"))) >= 3
        assert 0.40 < stats["horizon_row"] < 0.55
        assert abs(sum(stats[k] for k in depth_bin_names()) - 1) < 1e-9
        assert 0 <= stats["sky"] < 0.5
        # The per-row profile: lower rows see nearer ground, and the bottom band is a few metres away.
        profile = [stats[k] for k in row_band_names()]
        assert profile[-1] < profile[2] and 2.0 < profile[-1] < 10.0

    def test_city_statistics(self, tmp_path):
        src = VirtualCitySource(root=str(tmp_path), height=32, width=96, sequences={"train": 1},
                                frames_per_sequence=2, drone_fraction=0.0, shadow_texel_m=1.0)
        folder = src.prepare()
        pixels = np.stack([np.linspace(0.5, 0.99, 200), np.linspace(0.01, 0.99, 200)], 1)
        stats = city_stats(folder, "train", pixels)
        assert stats["frames"] == 2 and 0.35 < stats["horizon_row"] < 0.6
        assert abs(sum(stats[k] for k in depth_bin_names()) - 1) < 1e-9
