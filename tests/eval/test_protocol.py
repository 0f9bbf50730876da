"""The evaluation protocol (fcndepth.eval.protocol): crops, settings, the bilinear sampling, the counted pixels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.protocol import CROPS, Protocol, counted_pixels, crop_box, crop_mask, sample_bilinear
from tests.eval.metrics_cases import as_torch, random_case


class TestCrops:
    def test_crop_fractions(self) -> None:
        # int() truncates: on 370×1224, 0.99189189·370 = 366.99999… and 0.03594771·1224 = 43.99999…
        # (evaluate_depth.py's comment rounds these to 367 and 44).
        garg = crop_mask(370, 1224, "garg")
        rows, cols = garg.any(1).nonzero().flatten(), garg.any(0).nonzero().flatten()
        assert (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) == (151, 366, 43, 1180)
        garg = crop_mask(375, 1242, "garg")
        rows, cols = garg.any(1).nonzero().flatten(), garg.any(0).nonzero().flatten()
        assert (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) == (153, 371, 44, 1197)
        eigen = crop_mask(375, 1242, "eigen")
        rows, cols = eigen.any(1).nonzero().flatten(), eigen.any(0).nonzero().flatten()
        assert (int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1) == (124, 342, 44, 1197)
        assert int(crop_mask(7, 3, "bottom_half").sum()) == 4 * 3 and bool(crop_mask(7, 3, "bottom_half")[3:].all())
        assert bool(crop_mask(5, 6, "none").all())

    @pytest.mark.parametrize("height", [*range(1, 40), 192, 370, 375, 1080])
    def test_bottom_half_and_none_as_fractions(self, height: int) -> None:
        assert crop_box(height, 13, "bottom_half") == (height // 2, height, 0, 13)
        assert crop_box(height, 13, "none") == (0, height, 0, 13)

    def test_unknown_crop(self) -> None:
        with pytest.raises(ConfigError, match="metrics crop: unknown 'kb'"):
            crop_box(10, 10, "kb")
        assert [c.label for c in CROPS.values()] == ["no crop", "Garg crop", "Eigen crop", "bottom half"]


class TestProtocol:
    def test_defaults_coercion_and_dict(self) -> None:
        p = Protocol(min_depth_m=1, max_depth_m=40, crop="garg", median_scaling=1, averaging="pooled",
                     boundary_theta_px=5, boundary_min_valid=1)
        assert p.to_dict() == {
            "min_depth_m": 1.0, "max_depth_m": 40.0, "crop": "garg", "median_scaling": True, "averaging": "pooled",
            "resize": "bilinear prediction -> ground-truth size", "boundary_theta_px": 5.0, "boundary_min_valid": 1.0,
            "boundary_edges": "Canny sigma sqrt(2) px, thresholds 0.15/0.3, on min-max normalised log depth",
        }
        assert all(type(v) is float for k, v in p.to_dict().items() if k.endswith(("_m", "_px", "_valid")))
        assert p.median_scaling is True and p.counting == (1.0, 40.0, "garg")
        assert Protocol() == Protocol(1e-3, 80.0, "none", False, "per_image", 10.0, 0.5)
        with pytest.raises(dataclasses.FrozenInstanceError):
            p.crop = "none"

    def test_caption(self) -> None:
        assert Protocol(1e-3, 80.0, "garg", True, "pooled").describe() == (
            "depth 0.001-80 m, Garg crop, median scaling, pooled over pixels, "
            "boundary errors theta 10 px where >= 50% valid")
        assert Protocol(1e-3, 200.0, "bottom_half").describe().startswith(
            "depth 0.001-200 m, bottom half, no median scaling, mean over images, ")

    def test_errors(self) -> None:
        with pytest.raises(ConfigError, match="metrics.crop: unknown 'kb'"):
            Protocol(crop="kb")
        with pytest.raises(ConfigError, match="metrics.averaging"):
            Protocol(averaging="median")
        with pytest.raises(ConfigError, match="need 0 < min_depth_m < max_depth_m"):
            Protocol(min_depth_m=80.0, max_depth_m=80.0)


@pytest.mark.parametrize(("src", "dst"), [((12, 20), (24, 40)), ((192, 640), (375, 1242)), ((30, 50), (17, 23)),
                                          ((1, 7), (3, 5))])
def test_sample_bilinear_equals_a_full_resize(src, dst) -> None:
    g = torch.Generator().manual_seed(3)
    pred = torch.rand(2, 1, *src, generator=g, dtype=torch.float64) * 50
    full = torch.nn.functional.interpolate(pred, size=dst, mode="bilinear", align_corners=False).numpy()
    b, _, y, x = np.meshgrid(*(np.arange(n) for n in full.shape), indexing="ij")
    got = sample_bilinear(pred.numpy(), dst, b.reshape(-1), y.reshape(-1), x.reshape(-1))
    assert np.allclose(got, full.reshape(-1), rtol=1e-12, atol=1e-12)


class TestCountedPixels:
    @pytest.mark.parametrize("crop", list(CROPS))
    def test_equals_the_mask(self, crop: str) -> None:
        _, gt, valid = as_torch(*random_case(7))
        c = counted_pixels(gt, valid, 1.0, 80.0, crop)
        mask = valid & (gt > 1.0) & (gt < 80.0) & crop_mask(gt.shape[-2], gt.shape[-1], crop)
        assert c.shape == (3, 24, 40) and c.protocol == (1.0, 80.0, crop)
        assert c.counts == mask.sum((1, 2, 3)).tolist()
        assert np.array_equal(c.index, mask.reshape(-1).nonzero().flatten().numpy())  # image by image
        assert np.array_equal(c.gt, gt.reshape(-1)[c.index].double().numpy())
        assert np.array_equal(c.log_gt, np.log(c.gt)) and c.edge_maps is None

    def test_errors(self) -> None:
        gt = torch.full((1, 1, 4, 4), 10.0)
        with pytest.raises(ShapeError, match="bool mask"):
            counted_pixels(gt, torch.ones_like(gt))
        with pytest.raises(ShapeError, match="metrics valid"):
            counted_pixels(gt, torch.ones(1, 1, 4, 5, dtype=torch.bool))
        with pytest.raises(ConfigError, match="min_depth_m"):
            counted_pixels(gt, gt > 0, 0.0, 80.0)
