"""JPEG against Pillow at the same quality, pixelation against Pillow's BOX resizing (ImageNet-C).

The tests against Pillow run on every ``device`` (tests/augment/conftest.py).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
from PIL import Image

from fcndepth.augment.digital import Jpeg, Pixelate, box_shrink_matrix, jpeg, pixelate
from fcndepth.errors import ConfigError
from tests.augment.conftest import to_numpy


def _pillow_jpeg(frame: np.ndarray, quality: int) -> np.ndarray:
    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, "JPEG", quality=quality)
    return np.asarray(Image.open(buf).convert("RGB")) / 255.0


class TestJpeg:
    @pytest.mark.parametrize("quality", [7, 15, 25, 75])
    @pytest.mark.parametrize("grad", [False, True])
    def test_matches_pillow(self, frames_uint8, images, quality, grad, device):
        # Stated tolerance: mean |ours - Pillow| <= 0.012 (3 levels of 255), and at most half of Pillow's own
        # mean error against the original at qualities <= 25 (the codecs agree far better than either matches
        # the original image). kornia's differentiable codec runs with a gradient, on the plain path and off the
        # CPU; the CPU engine *is* Pillow's round trip (exact: tests/augment/test_fast_paths.py).
        ref = np.stack([_pillow_jpeg(f, quality) for f in frames_uint8])
        out = to_numpy(jpeg(images.to(device).clone().requires_grad_(grad), quality))
        diff = np.abs(out - ref).mean()
        assert diff <= 0.012
        if quality <= 25:
            assert diff <= 0.5 * np.abs(ref - to_numpy(images)).mean()

    def test_module_and_gradient(self, images):
        assert torch.equal(Jpeg(20)(images), jpeg(images, 20))
        x = images[:1].clone().requires_grad_(True)
        jpeg(x, 30).sum().backward()
        assert x.grad is not None and torch.isfinite(x.grad).all() and float(x.grad.abs().sum()) > 0

    def test_exceptions(self, images):
        with pytest.raises(ConfigError, match=r"quality: expected a value in \[1, 100\], got 0"):
            jpeg(images, 0)


class TestPixelate:
    @pytest.mark.parametrize("factor", [0.6, 0.5, 0.4, 0.3, 0.25])
    def test_matches_pillow_box(self, frames_uint8, images, factor, device):
        # Pillow rounds its intermediate to 8 bits: agreement within one level.
        h, w = frames_uint8[0].shape[:2]
        small = (int(w * factor), int(h * factor))
        ref = np.stack([
            np.asarray(Image.fromarray(f).resize(small, Image.BOX).resize((w, h), Image.BOX)) / 255.0
            for f in frames_uint8
        ])
        assert np.abs(to_numpy(pixelate(images.to(device), factor)) - ref).max() <= 1.01 / 255

    def test_box_matrix_integer_ratio_is_block_mean(self):
        m = box_shrink_matrix(6, 3, torch.float64, torch.device("cpu"))
        assert torch.allclose(m, torch.tensor([[0.5, 0.5, 0, 0, 0, 0], [0, 0, 0.5, 0.5, 0, 0], [0, 0, 0, 0, 0.5, 0.5]],
                                              dtype=torch.float64))

    def test_identity_module_exceptions(self, images):
        assert torch.equal(pixelate(images, 1.0), images)
        assert torch.equal(Pixelate(0.5)(images), pixelate(images, 0.5))
        with pytest.raises(ConfigError, match=r"factor: expected a value in \(0, 1\], got 0"):
            pixelate(images, 0)
