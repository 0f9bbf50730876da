"""Mirrored, motionless, recoloured and zoomed training pairs: every field of a batch stays consistent with the rest."""

from __future__ import annotations

import numpy as np
import torch

from fcndepth.augment.warp import backward_warp
from fcndepth.training.pairs import (
    CHANNEL_ORDERS,
    blank_images,
    draw_mask,
    hflip_pairs,
    recolour,
    recolour_pairs,
    static_pairs,
    zoom_pairs,
    zoom_windows,
)


def batch(b: int = 3, h: int = 8, w: int = 12, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    angle = 0.1
    T = torch.eye(4).repeat(b, 1, 1)
    T[:, 0, 0], T[:, 0, 2], T[:, 2, 0], T[:, 2, 2] = np.cos(angle), np.sin(angle), -np.sin(angle), np.cos(angle)
    T[:, :3, 3] = torch.tensor([0.3, -0.1, -1.2])
    return {
        "image_t": torch.rand(b, 3, h, w, generator=g),
        "image_prev": torch.rand(b, 3, h, w, generator=g),
        "depth": torch.rand(b, 1, h, w, generator=g) * 50 + 1,
        "valid": torch.rand(b, 1, h, w, generator=g) > 0.3,
        "flow_gt": torch.randn(b, 2, h, w, generator=g) * 2,
        "flow_valid": torch.rand(b, 1, h, w, generator=g) > 0.2,
        "K": torch.tensor([[7.0, 0, 5.3], [0, 7.0, 3.6], [0, 0, 1]]).repeat(b, 1, 1),
        "T_prev_from_t": T,
        "has_prev": torch.ones(b, dtype=torch.bool),
        "name": [f"f{i}" for i in range(b)],
    }


class TestHflip:
    def test_only_masked_pairs_change(self) -> None:
        x = batch()
        mask = torch.tensor([True, False, True])
        y = hflip_pairs(x, mask)
        torch.testing.assert_close(y["image_t"][0], x["image_t"][0].flip(-1))
        torch.testing.assert_close(y["image_t"][1], x["image_t"][1])
        assert torch.equal(y["valid"][2], x["valid"][2].flip(-1))
        assert y["name"] == x["name"] and torch.equal(y["K"][1], x["K"][1])

    def test_twice_is_identity(self) -> None:
        x = batch()
        mask = torch.tensor([True, True, False])
        y = hflip_pairs(hflip_pairs(x, mask), mask)
        for key in ("image_t", "image_prev", "depth", "flow_gt", "K", "T_prev_from_t"):
            torch.testing.assert_close(y[key], x[key], atol=1e-6, rtol=0)

    def test_flow_still_warps_the_mirrored_frames(self) -> None:
        # Warping frame t-1 by the flow gives frame t's grid; mirroring both sides must commute with it.
        x = batch()
        mask = torch.ones(3, dtype=torch.bool)
        y = hflip_pairs(x, mask)
        before = backward_warp(x["image_prev"], x["flow_gt"])
        after = backward_warp(y["image_prev"], y["flow_gt"])
        torch.testing.assert_close(after, before.flip(-1), atol=1e-5, rtol=0)

    def test_k_projects_mirrored_points(self) -> None:
        x = batch(b=1)
        y = hflip_pairs(x, torch.ones(1, dtype=torch.bool))
        P = torch.tensor([1.7, 0.4, 9.0])
        Pm = P * torch.tensor([-1.0, 1.0, 1.0])
        u = (x["K"][0] @ P)[0] / P[2]
        um = (y["K"][0] @ Pm)[0] / Pm[2]
        assert abs(float(um) - (12 - 1 - float(u))) < 1e-5

    def test_pose_acts_on_mirrored_points(self) -> None:
        x = batch(b=1)
        y = hflip_pairs(x, torch.ones(1, dtype=torch.bool))
        S = torch.diag(torch.tensor([-1.0, 1, 1, 1]))
        p = torch.tensor([2.0, -0.5, 11.0, 1.0])
        torch.testing.assert_close(y["T_prev_from_t"][0] @ (S @ p), S @ (x["T_prev_from_t"][0] @ p))
        assert abs(float(torch.linalg.det(y["T_prev_from_t"][0, :3, :3])) - 1) < 1e-5


class TestStatic:
    def test_masked_pairs_have_no_motion(self) -> None:
        x = batch()
        mask = torch.tensor([False, True, False])
        y = static_pairs(x, mask)
        assert torch.equal(y["image_prev"][1], x["image_t"][1])
        assert torch.equal(y["image_prev"][0], x["image_prev"][0])
        assert torch.equal(y["flow_gt"][1], torch.zeros_like(x["flow_gt"][1]))
        assert torch.equal(y["T_prev_from_t"][1], torch.eye(4))
        assert y["has_prev"].tolist() == [True, False, True]
        assert torch.equal(x["has_prev"], torch.ones(3, dtype=torch.bool))  # the input batch is left alone


class TestDrawMask:
    def test_zero_draws_nothing(self) -> None:
        g = torch.Generator().manual_seed(5)
        state = g.get_state()
        assert draw_mask(4, 0.0, g) is None
        assert torch.equal(g.get_state(), state)

    def test_share(self) -> None:
        g = torch.Generator().manual_seed(5)
        m = draw_mask(20000, 0.3, g)
        assert m.dtype == torch.bool and abs(m.float().mean().item() - 0.3) < 0.02
        assert bool(draw_mask(10, 1.0, g).all())


def recolour_reference(image: np.ndarray, order, hue_rad: float, saturation: float) -> np.ndarray:
    """float64 scikit-image: reorder channels, rotate the HSV hue by hue_rad, scale and clip the saturation."""
    from skimage.color import hsv2rgb, rgb2hsv

    hsv = rgb2hsv(image[list(order)].transpose(1, 2, 0))
    hsv[..., 0] = (hsv[..., 0] + hue_rad / (2 * np.pi)) % 1.0
    hsv[..., 1] = np.clip(hsv[..., 1] * saturation, 0.0, 1.0)
    return hsv2rgb(hsv).transpose(2, 0, 1)


class TestRecolour:
    def test_matches_scikit_image(self) -> None:
        g = torch.Generator().manual_seed(3)
        # Keep colours away from grey, where the hue is undefined and rounding can pick another one.
        images = 0.1 + 0.8 * torch.rand(3, 3, 6, 7, generator=g, dtype=torch.float64)
        order = CHANNEL_ORDERS[[5, 0, 3]]
        hue = torch.tensor([2.0, -0.7, 3.0], dtype=torch.float64)
        sat = torch.tensor([0.4, 1.0, 1.4], dtype=torch.float64)
        got = recolour(images, order, hue, sat).numpy()
        for i in range(3):
            want = recolour_reference(images[i].numpy(), order[i].tolist(), float(hue[i]), float(sat[i]))
            np.testing.assert_allclose(got[i], want, atol=1e-5)

    def test_grey_stays_grey_and_order_only_permutes(self) -> None:
        grey = torch.linspace(0, 1, 12).view(1, 1, 3, 4).expand(2, 3, 3, 4).contiguous()
        out = recolour(grey, CHANNEL_ORDERS[[1, 4]], torch.tensor([1.0, -2.5]), torch.tensor([0.5, 1.5]))
        torch.testing.assert_close(out, grey, atol=1e-6, rtol=0)
        x = torch.rand(1, 3, 4, 5)
        same = recolour(x, CHANNEL_ORDERS[[3]], torch.zeros(1), torch.ones(1))
        torch.testing.assert_close(same, x[:, [1, 2, 0]], atol=1e-5, rtol=0)

    def test_both_frames_of_a_pair_get_the_same_colours(self) -> None:
        x = batch()
        x["image_prev"] = x["image_t"].clone()
        mask = torch.tensor([True, False, True])
        y = recolour_pairs(x, mask, torch.Generator().manual_seed(0))
        torch.testing.assert_close(y["image_prev"], y["image_t"])
        assert not torch.allclose(y["image_t"][0], x["image_t"][0], atol=1e-3)
        torch.testing.assert_close(y["image_t"][1], x["image_t"][1])
        for key in ("depth", "valid", "flow_gt", "K", "T_prev_from_t"):
            assert y[key] is x[key]
        assert float(y["image_t"].min()) >= 0.0 and float(y["image_t"].max()) <= 1.0

    def test_settings_range(self) -> None:
        import pytest

        from fcndepth.errors import ConfigError
        from fcndepth.training.settings import TrainerSettings

        with pytest.raises(ConfigError, match="recolour_prob"):
            TrainerSettings(recolour_prob=1.5)


class TestZoom:
    """zoom_pairs against scikit-image's warp and against the rays of K: the zoomed frame is the longer lens's view."""

    H, W = 16, 24

    def zoomed(self, x: dict, mask: torch.Tensor, seed: int = 5, max_zoom: float = 1.6) -> tuple[dict, tuple]:
        draws = zoom_windows(mask, max_zoom, torch.Generator().manual_seed(seed), self.H, self.W)
        return zoom_pairs(x, mask, torch.Generator().manual_seed(seed), max_zoom), draws

    def test_frames_match_skimage_warp(self) -> None:
        from skimage.transform import AffineTransform, warp

        x = batch(b=2, h=self.H, w=self.W)
        mask = torch.tensor([True, True])
        y, (s, x0, y0) = self.zoomed(x, mask)
        for i in range(2):
            # output (col, row) -> source (x0 + (col + 0.5) / s - 0.5, ...), pixel centres at integer indices
            si, xi, yi = float(s[i]), float(x0[i]), float(y0[i])
            tf = AffineTransform(matrix=np.array([[1 / si, 0, xi + 0.5 / si - 0.5], [0, 1 / si, yi + 0.5 / si - 0.5],
                                                  [0, 0, 1]]))
            for key in ("image_t", "image_prev"):
                src = x[key][i].permute(1, 2, 0).double().numpy()
                want = warp(src, tf, order=1, mode="edge", preserve_range=True)
                got = y[key][i].permute(1, 2, 0).double().numpy()
                np.testing.assert_allclose(got, want, atol=2e-5)

    def test_k_follows_the_rays(self) -> None:
        # A frame whose channels are linear in the ray (u - c_x) / f_x, (v - c_y) / f_y: bilinear resampling is
        # exact for it, so the zoomed frame must hold the rays of the zoomed K at every interior pixel.
        x = batch(b=3, h=self.H, w=self.W)
        K = x["K"]
        v, u = torch.meshgrid(torch.arange(self.H, dtype=torch.float64), torch.arange(self.W, dtype=torch.float64),
                              indexing="ij")
        rx = (u - K[0, 0, 2].double()) / K[0, 0, 0].double()
        ry = (v - K[0, 1, 2].double()) / K[0, 1, 1].double()
        img = torch.stack([0.5 + 0.2 * rx, 0.5 + 0.2 * ry, torch.full_like(rx, 0.5)]).float()
        x["image_t"] = img.expand(3, -1, -1, -1).clone()
        mask = torch.tensor([True, False, True])
        y, (s, _, _) = self.zoomed(x, mask)
        Kz = y["K"].double()
        for i in range(3):
            want_x = 0.5 + 0.2 * (u - Kz[i, 0, 2]) / Kz[i, 0, 0]
            want_y = 0.5 + 0.2 * (v - Kz[i, 1, 2]) / Kz[i, 1, 1]
            got = y["image_t"][i].double()
            np.testing.assert_allclose(got[0, 1:-1, 1:-1].numpy(), want_x[1:-1, 1:-1].numpy(), atol=1e-5)
            np.testing.assert_allclose(got[1, 1:-1, 1:-1].numpy(), want_y[1:-1, 1:-1].numpy(), atol=1e-5)
        assert abs(float(Kz[0, 0, 0]) - float(s[0]) * 7.0) < 1e-5 and torch.equal(y["K"][1], x["K"][1])

    def test_flow_scales_and_labels_stay_labels(self) -> None:
        x = batch(b=2, h=self.H, w=self.W)
        x["flow_gt"] = torch.tensor([3.0, -2.0]).view(1, 2, 1, 1).expand(2, 2, self.H, self.W).clone()
        x["class_id"] = torch.randint(0, 7, (2, 1, self.H, self.W), generator=torch.Generator().manual_seed(1))
        mask = torch.tensor([True, False])
        y, (s, _, _) = self.zoomed(x, mask)
        torch.testing.assert_close(y["flow_gt"][0], x["flow_gt"][0] * float(s[0]))
        torch.testing.assert_close(y["flow_gt"][1], x["flow_gt"][1])
        assert y["class_id"].dtype == x["class_id"].dtype and y["valid"].dtype == torch.bool
        assert set(y["class_id"][0].unique().tolist()) <= set(x["class_id"][0].unique().tolist())
        assert set(y["depth"][0].unique().tolist()) <= set(x["depth"][0].unique().tolist())  # nearest: no blends
        assert torch.equal(y["T_prev_from_t"], x["T_prev_from_t"]) and y["name"] == x["name"]
        for key in ("image_t", "depth", "valid", "flow_valid"):
            assert torch.equal(y[key][1], x[key][1])

    def test_draws_do_not_depend_on_the_mask(self) -> None:
        a = zoom_windows(torch.tensor([True, False, True]), 1.3, torch.Generator().manual_seed(2), 8, 8)
        b = zoom_windows(torch.tensor([True, True, True]), 1.3, torch.Generator().manual_seed(2), 8, 8)
        assert float(a[0][1]) == 1.0 and torch.equal(a[0][0], b[0][0]) and torch.equal(a[1][2], b[1][2])
        s, x0, y0 = b
        assert bool(((s >= 1) & (s <= 1.3)).all())
        assert bool(((x0 >= 0) & (x0 + 8 / s <= 8 + 1e-9) & (y0 >= 0) & (y0 + 8 / s <= 8 + 1e-9)).all())

    def test_settings_are_checked(self) -> None:
        import pytest

        from fcndepth.errors import ConfigError
        from fcndepth.training.settings import TrainerSettings

        with pytest.raises(ConfigError, match="max_zoom"):
            TrainerSettings(max_zoom=0.5)
        with pytest.raises(ConfigError, match="zoom_prob"):
            TrainerSettings(zoom_prob=2.0)


class TestBlankImages:
    def test_masked_rows_become_their_mean_and_flow_stays(self) -> None:
        g = torch.Generator().manual_seed(3)
        x = torch.rand(3, 5, 4, 6, generator=g)
        out = blank_images(x, torch.tensor([False, True, False]))
        # By hand for row 1: each of the three image channels is its own spatial mean everywhere.
        for c in range(3):
            np.testing.assert_allclose(out[1, c].numpy(), np.full((4, 6), x[1, c].numpy().mean()), rtol=1e-6)
        assert torch.equal(out[1, 3:], x[1, 3:])  # the flow is untouched
        assert torch.equal(out[0], x[0]) and torch.equal(out[2], x[2])  # unmasked rows untouched
        assert not torch.equal(out, x)

    def test_no_mask_is_the_same_tensor(self) -> None:
        x = torch.rand(2, 5, 4, 4)
        assert blank_images(x, torch.zeros(2, dtype=torch.bool)) is x

    def test_settings_range(self) -> None:
        import pytest

        from fcndepth.errors import ConfigError
        from fcndepth.training.settings import TrainerSettings

        with pytest.raises(ConfigError, match="image_drop_prob"):
            TrainerSettings(image_drop_prob=-0.1)
