"""Camera-aware input channels: values against a float64 numpy reference, K handling, the FCN option, export."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.models.camera import camera_channels, kitti_like_intrinsics
from fcndepth.models.fcn import DepthFCN

CPU = torch.device("cpu")
TINY = (4, 4, 8, 8, 16)


def reference(K: np.ndarray, h: int, w: int, cam_h: float, lo: float, hi: float) -> np.ndarray:
    """The three channels in float64 numpy, pixel by pixel."""
    out = np.zeros((3, h, w))
    for v in range(h):
        for u in range(w):
            x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
            z = cam_h / y if y > 0 else np.inf
            z = min(z, hi)
            out[:, v, u] = x, y, np.clip((np.log(z) - np.log(lo)) / (np.log(hi) - np.log(lo)), 0, 1)
    return out


class TestCameraChannels:
    def test_against_numpy(self) -> None:
        K = np.array([[[50.0, 0, 11.5], [0, 45.0, 3.2], [0, 0, 1]], [[80.0, 0, 9.0], [0, 80.0, 4.0], [0, 0, 1]]])
        got = camera_channels(torch.tensor(K, dtype=torch.float32), 2, 12, 24, 1.65, 0.5, 200.0, torch.float32, CPU)
        assert got.shape == (2, 3, 12, 24) and got.dtype == torch.float32
        for b in range(2):
            np.testing.assert_allclose(got[b].numpy(), reference(K[b], 12, 24, 1.65, 0.5, 200.0), atol=2e-6)

    def test_hand_computed_ground(self) -> None:
        # f = 10, c_y = 1: row 3 looks 0.2 below the horizon, so a ground plane 2 m down is 10 m away.
        K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        c = camera_channels(K, 1, 4, 5, 2.0, 1.0, 100.0, torch.float64, CPU)
        assert c[0, 2, 3, 0].item() == pytest.approx(np.log(10.0) / np.log(100.0))
        assert c[0, 2, 1, 4].item() == 1.0  # the horizon row: the far end of the range
        assert c[0, 2, 0, 0].item() == 1.0  # above the horizon
        assert c[0, 0, 0, 4].item() == pytest.approx(0.2) and c[0, 1, 0, 0].item() == pytest.approx(-0.1)

    def test_default_k_is_kitti_like(self) -> None:
        K = kitti_like_intrinsics(32, 64)
        assert K[0, 0].item() == pytest.approx(0.58 * 64) and K[1, 2].item() == pytest.approx(15.5)
        none = camera_channels(None, 3, 32, 64, 1.65, 0.5, 200.0, torch.float32, CPU)
        given = camera_channels(K.float().expand(3, 3, 3), 3, 32, 64, 1.65, 0.5, 200.0, torch.float32, CPU)
        torch.testing.assert_close(none, given)

    def test_dtype_follows_request(self) -> None:
        c = camera_channels(None, 1, 16, 16, 1.65, 0.5, 200.0, torch.bfloat16, CPU)
        assert c.dtype == torch.bfloat16


class TestCameraFCN:
    def net(self) -> DepthFCN:
        torch.manual_seed(0)
        return DepthFCN(widths=TINY, camera_channels=True).eval()

    def test_first_layer_takes_three_more_channels(self) -> None:
        net = self.net()
        assert net.in_channels == 5 and net.enc1[0].in_channels == 8
        assert DepthFCN(widths=TINY, inputs="image", camera_channels=True).enc1[0].in_channels == 6

    def test_output_depends_on_k(self) -> None:
        net, x = self.net(), torch.rand(2, 5, 32, 64)
        K1 = kitti_like_intrinsics(32, 64).float().expand(2, 3, 3)
        K2 = K1.clone()
        K2[:, 1, 2] -= 8.0  # the horizon 8 rows higher
        with torch.no_grad():
            assert (net(x, K=K1) - net(x, K=K2)).abs().max() > 1e-6
            torch.testing.assert_close(net(x, K=K1), net(x))  # None = the KITTI-like default

    def test_without_option_k_is_ignored(self) -> None:
        torch.manual_seed(0)
        net, x = DepthFCN(widths=TINY).eval(), torch.rand(1, 5, 32, 64)
        with torch.no_grad():
            torch.testing.assert_close(net(x, K=torch.eye(3)[None] * 30), net(x))

    def test_bad_k(self) -> None:
        net, x = self.net(), torch.rand(2, 5, 32, 64)
        with pytest.raises(ShapeError, match="K"):
            net(x, K=torch.eye(3)[None])
        with pytest.raises(ShapeError, match="positive f_x"):
            net(x, K=torch.zeros(2, 3, 3))
        with pytest.raises(ConfigError, match="camera_height_m"):
            DepthFCN(widths=TINY, camera_channels=True, camera_height_m=0.0)

    def test_scripted_and_traced_match_eager(self) -> None:
        net, x = self.net(), torch.rand(1, 5, 32, 64)
        K = kitti_like_intrinsics(32, 64).float()[None]
        with torch.no_grad():
            ref = net(x, K=K)
            torch.testing.assert_close(torch.jit.script(net)(x, K), ref, rtol=1e-4, atol=1e-4)
            torch.testing.assert_close(torch.jit.trace(net, (x,))(x), net(x), rtol=1e-4, atol=1e-4)

    def test_gradient_reaches_first_layer(self) -> None:
        net = self.net().train()
        net(torch.rand(1, 5, 32, 64)).mean().backward()
        assert net.enc1[0].weight.grad[:, 5:].abs().sum() > 0


class TestGroundPrior:
    def test_zero_residual_is_the_flat_road(self) -> None:
        from fcndepth.models.baselines import GroundPlane

        torch.manual_seed(0)
        net = DepthFCN(widths=TINY, camera_channels=True, ground_prior=True, ground_prior_far_m=80.0).eval()
        torch.nn.init.zeros_(net.up3.weight)
        torch.nn.init.zeros_(net.up3.bias)
        K = torch.tensor([[[37.0, 0, 31.5], [0, 37.0, 14.2], [0, 0, 1]], [[30.0, 0, 30.0], [0, 33.0, 17.9], [0, 0, 1]]])
        with torch.no_grad():
            got = net(torch.rand(2, 5, 32, 64), K=K)
            road = GroundPlane(max_depth_m=80.0)(torch.rand(2, 3, 32, 64), K)
        torch.testing.assert_close(got, road, rtol=1e-4, atol=0)

    def test_score_round_trips_through_the_head(self) -> None:
        from fcndepth.models.camera import ground_prior_score
        from fcndepth.models.layers import LogDepthHead

        K = kitti_like_intrinsics(16, 48).float()[None]
        z = ground_prior_score(K, 1, 16, 48, 1.65, 60.0, 0.5, 200.0, CPU)
        d = LogDepthHead(0.5, 200.0)(z)
        rows = torch.arange(16.0)
        ray = (rows - K[0, 1, 2]) / K[0, 1, 1]
        expect = torch.where(ray > 1.65 / 60.0, 1.65 / ray.clamp_min(1e-9), torch.tensor(60.0))
        torch.testing.assert_close(d[0, 0, :, 5], expect, rtol=1e-4, atol=0)

    def test_zero_residual_is_the_street_canyon(self) -> None:
        from fcndepth.models.baselines import GroundPlane

        torch.manual_seed(0)
        net = DepthFCN(widths=TINY, camera_channels=True, ground_prior=True, ground_prior_far_m=80.0,
                       street_half_width_m=9.0).eval()
        torch.nn.init.zeros_(net.up3.weight)
        torch.nn.init.zeros_(net.up3.bias)
        K = torch.tensor([[[37.0, 0, 31.5], [0, 37.0, 14.2], [0, 0, 1]]])
        with torch.no_grad():
            got = net(torch.rand(1, 5, 32, 64), K=K)
            canyon = GroundPlane(max_depth_m=80.0, street_half_width_m=9.0)(torch.rand(1, 3, 32, 64), K)
        torch.testing.assert_close(got, canyon, rtol=1e-4, atol=0)
        assert float(got[0, 0, 0, 0]) == pytest.approx(9.0 * 37.0 / 31.5, rel=1e-4)  # the left wall, top corner

    def test_street_width_is_checked(self) -> None:
        with pytest.raises(ConfigError, match="street_half_width_m"):
            DepthFCN(widths=TINY, ground_prior=True, street_half_width_m=float("nan"))

    def test_far_depth_inside_the_range(self) -> None:
        with pytest.raises(ConfigError, match="ground_prior_far_m"):
            DepthFCN(widths=TINY, ground_prior=True, ground_prior_far_m=500.0)

    def test_far_depth_unchecked_without_the_prior(self) -> None:
        assert not DepthFCN(widths=TINY, max_depth_m=40.0).cues.ground_prior


class TestRoadAnchor:
    """anchor_to_road against a numpy reference: per image, the band's median log ratio to the flat road is 0."""

    K = torch.tensor([[[37.0, 0, 31.5], [0, 37.0, 14.2], [0, 0, 1]], [[30.0, 0, 30.0], [0, 33.0, 17.9], [0, 0, 1]]])

    @staticmethod
    def road(K: np.ndarray, h: int, w: int, cam_h: float, far: float) -> np.ndarray:
        ray = (np.arange(h, dtype=np.float64) - K[1, 2]) / K[1, 1]
        z = np.where(ray > cam_h / far, cam_h / np.maximum(ray, 1e-12), far)
        return np.repeat(z[:, None], w, axis=1)

    def test_band_is_bottom_eighth_middle_two_fifths(self) -> None:
        from fcndepth.models.camera import anchor_band

        assert anchor_band(32, 64) == (28, 19, 45)  # 32 / 8 = 4 rows; round(19.2), round(44.8)
        assert anchor_band(128, 416) == (112, 125, 291)
        assert anchor_band(8, 5) == (7, 2, 4)

    def test_against_numpy(self) -> None:
        from fcndepth.models.camera import anchor_to_road

        gen = torch.Generator().manual_seed(3)
        depth = torch.exp(torch.rand(2, 1, 32, 64, generator=gen, dtype=torch.float64) * 4.0).float()
        got = anchor_to_road(depth, self.K, 1.65, 0.5, 200.0)
        for i in range(2):
            road = self.road(self.K[i].double().numpy(), 32, 64, 1.65, 200.0)
            d = depth[i, 0].double().numpy()
            # torch's median of an even count is the lower of the two middle values
            ratios = np.sort(np.log(d[28:, 19:45] / road[28:, 19:45]).ravel())
            shift = ratios[(ratios.size - 1) // 2]
            expect = np.clip(d * np.exp(-shift), 0.5, 200.0)
            np.testing.assert_allclose(got[i, 0].numpy(), expect, rtol=2e-5)

    def test_scale_is_undone_and_a_near_car_in_the_band_does_not_move_it(self) -> None:
        from fcndepth.models.camera import anchor_to_road, street_depth

        road = street_depth(self.K, 2, 32, 64, 1.65, 80.0, 0.0, CPU)
        scene = road.clone()
        scene[:, :, 26:, 19:27] = 2.0  # a car's bumper over a third of the band's columns
        torch.testing.assert_close(anchor_to_road(scene * 2.7, self.K, 1.65, 0.5, 200.0), scene, rtol=1e-5, atol=0)

    def test_network_output_is_anchored_and_in_range(self) -> None:
        from fcndepth.models.camera import anchor_band, street_depth

        torch.manual_seed(0)
        net = DepthFCN(widths=TINY, camera_channels=True, ground_prior=True, road_anchor=True).eval()
        with torch.no_grad():
            torch.nn.init.normal_(net.up3.weight, std=0.5)
            out = net(torch.rand(2, 5, 32, 64), K=self.K)
        road = street_depth(self.K, 2, 32, 64, 1.65, 200.0, 0.0, CPU)
        r0, c0, c1 = anchor_band(32, 64)
        med = torch.log(out[:, :, r0:, c0:c1] / road[:, :, r0:, c0:c1]).flatten(1).median(dim=1).values
        torch.testing.assert_close(med, torch.zeros(2), atol=1e-5, rtol=0)
        assert float(out.min()) >= 0.5 and float(out.max()) <= 200.0

    def test_anchor_needs_valid_intrinsics(self) -> None:
        net = DepthFCN(widths=TINY, road_anchor=True)
        with pytest.raises(ShapeError):
            net(torch.rand(2, 5, 32, 64), K=torch.eye(3)[None])

    def test_scripted_matches_eager(self) -> None:
        torch.manual_seed(1)
        net = DepthFCN(widths=TINY, camera_channels=True, ground_prior=True, road_anchor=True).eval()
        x = torch.rand(2, 5, 32, 64)
        with torch.no_grad():
            torch.testing.assert_close(torch.jit.script(net)(x, self.K), net(x, K=self.K), rtol=1e-5, atol=1e-5)


class TestFastNetworkCues:
    """FastDepthFCN takes the same camera options through the same CameraCues as DepthFCN."""

    K = torch.tensor([[[37.0, 0, 31.5], [0, 37.0, 14.2], [0, 0, 1]], [[30.0, 0, 30.0], [0, 33.0, 17.9], [0, 0, 1]]])

    def fast(self, **options):
        from fcndepth.models.fast import FastDepthFCN

        torch.manual_seed(0)
        return FastDepthFCN(widths=TINY, decoder_widths=(16, 8), **options).eval()

    def test_zero_residual_is_the_street_canyon(self) -> None:
        from fcndepth.models.baselines import GroundPlane

        net = self.fast(camera_channels=True, ground_prior=True, ground_prior_far_m=80.0, street_half_width_m=9.0)
        torch.nn.init.zeros_(net.score.weight)
        torch.nn.init.zeros_(net.score.bias)
        with torch.no_grad():
            got = net(torch.rand(2, 5, 32, 64), K=self.K)
            canyon = GroundPlane(max_depth_m=80.0, street_half_width_m=9.0)(torch.rand(2, 3, 32, 64), self.K)
        torch.testing.assert_close(got, canyon, rtol=1e-4, atol=0)

    def test_camera_channels_widen_the_first_layer_and_read_k(self) -> None:
        plain, cam = self.fast(), self.fast(camera_channels=True)
        assert plain.enc1[0].weight.shape[1] == 5 and cam.enc1[0].weight.shape[1] == 8
        x = torch.rand(2, 5, 32, 64)
        with torch.no_grad():
            assert not torch.allclose(cam(x, K=self.K), cam(x))  # K None: the KITTI-like default
            torch.testing.assert_close(plain(x, K=self.K), plain(x))  # no cues: K is not read
        with pytest.raises(ShapeError, match="K"):
            cam(x, K=torch.eye(3)[None])

    def test_anchor_and_scripting(self) -> None:
        from fcndepth.models.camera import anchor_band, street_depth

        net = self.fast(camera_channels=True, ground_prior=True, road_anchor=True)
        x = torch.rand(2, 5, 32, 64)
        with torch.no_grad():
            out = net(x, K=self.K)
            torch.testing.assert_close(torch.jit.script(net)(x, self.K), out, rtol=1e-5, atol=1e-5)
        road = street_depth(self.K, 2, 32, 64, 1.65, 200.0, 0.0, CPU)
        r0, c0, c1 = anchor_band(32, 64)
        med = torch.log(out[:, :, r0:, c0:c1] / road[:, :, r0:, c0:c1]).flatten(1).median(dim=1).values
        torch.testing.assert_close(med, torch.zeros(2), atol=1e-5, rtol=0)

    def test_bad_options_name_the_field(self) -> None:
        with pytest.raises(ConfigError, match="camera_height_m"):
            self.fast(camera_channels=True, camera_height_m=-1.0)
        with pytest.raises(ConfigError, match="ground_prior_far_m"):
            self.fast(ground_prior=True, ground_prior_far_m=500.0)
