"""Darkening, brightness, contrast and gamma against numpy / scikit-image implementations of the formulas.

The tests against the formulas run on every ``device`` (tests/augment/conftest.py).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skimage.color import hsv2rgb, rgb2hsv

from fcndepth.augment.photometric import (
    Brightness,
    Contrast,
    Darken,
    GammaCorrect,
    brightness,
    contrast,
    darken,
    gamma_correct,
)
from fcndepth.errors import ConfigError, ShapeError
from tests.augment.conftest import to_numpy


def _interior(shape=(2, 3, 5, 6)) -> torch.Tensor:
    # Values away from 0 and 1 so that clipping does not make the function non-differentiable.
    torch.manual_seed(0)
    return (torch.rand(*shape, dtype=torch.float64) * 0.6 + 0.2).requires_grad_(True)


class TestDarken:
    def test_matches_numpy(self, images, device):
        x = to_numpy(images)
        assert np.allclose(to_numpy(darken(images.to(device), 0.4, 1.5)), 0.4 * x**1.5, atol=1e-6)

    def test_hand_value(self):
        assert darken(torch.full((1, 3, 1, 1), 0.25), 0.4, 1.5).flatten()[0].item() == pytest.approx(0.05)

    def test_per_sample_parameters(self, images):
        out = darken(images, torch.tensor([0.2, 0.4, 0.6]), torch.tensor([1.0, 1.5, 2.0]))
        for i, (g, e) in enumerate([(0.2, 1.0), (0.4, 1.5), (0.6, 2.0)]):
            assert torch.allclose(out[i], darken(images[i : i + 1], g, e)[0], atol=1e-6)

    def test_module_and_gradcheck(self, images):
        assert torch.equal(Darken(0.4, 1.5)(images), darken(images, 0.4, 1.5))
        assert torch.autograd.gradcheck(lambda t: darken(t, 0.4, 1.5), (_interior(),))

    def test_exceptions(self, images):
        with pytest.raises(ConfigError, match=r"gain: expected a value in \[0, 1\], got 1.5"):
            darken(images, 1.5, 1.0)
        with pytest.raises(ConfigError, match=r"gain: expected a float or a \(3,\) tensor, got shape \(2,\)"):
            darken(images, torch.tensor([0.1, 0.2]), 1.0)


class TestGamma:
    def test_matches_numpy_and_module(self, images, device):
        x = images.to(device)
        assert np.allclose(to_numpy(gamma_correct(x, 2.2)), to_numpy(images) ** 2.2, atol=1e-6)
        assert torch.equal(GammaCorrect(2.2)(x), gamma_correct(x, 2.2))

    def test_gradcheck(self):
        assert torch.autograd.gradcheck(lambda t: gamma_correct(t, 1.7), (_interior(),))


class TestBrightness:
    @pytest.mark.parametrize("delta", [0.1, 0.3, 0.5, -0.2])
    def test_matches_skimage_hsv(self, images, delta, device):
        # ImageNet-C: HSV, V + delta, clip, back to RGB (scikit-image's colour conversions).
        ref = []
        for img in to_numpy(images):
            hsv = rgb2hsv(img)
            hsv[..., 2] = np.clip(hsv[..., 2] + delta, 0, 1)
            ref.append(hsv2rgb(hsv))
        assert np.abs(to_numpy(brightness(images.to(device), delta)) - np.stack(ref)).max() < 1e-5

    def test_black_pixels_become_grey(self):
        out = brightness(torch.zeros(1, 3, 2, 2), 0.3)
        assert torch.allclose(out, torch.full_like(out, 0.3))

    def test_module_and_gradcheck(self, images):
        assert torch.equal(Brightness(0.2)(images), brightness(images, 0.2))
        assert torch.autograd.gradcheck(lambda t: brightness(t, 0.1), (_interior(),))


class TestContrast:
    @pytest.mark.parametrize("factor", [0.4, 0.05, 1.5])
    def test_matches_numpy(self, images, factor, device):
        x = to_numpy(images)
        means = x.mean(axis=(1, 2), keepdims=True)
        ref = np.clip((x - means) * factor + means, 0, 1)
        assert np.abs(to_numpy(contrast(images.to(device), factor)) - ref).max() < 1e-6

    def test_mean_preserving(self, images):
        out = contrast(images, 0.3)
        assert torch.allclose(out.mean(dim=(-2, -1)), images.mean(dim=(-2, -1)), atol=1e-6)

    def test_noncontiguous_module_gradcheck(self, images):
        x = images.transpose(-1, -2).contiguous().transpose(-1, -2)
        assert torch.allclose(contrast(x, 0.5), contrast(images, 0.5))
        assert torch.equal(Contrast(0.5)(images), contrast(images, 0.5))
        assert torch.autograd.gradcheck(lambda t: contrast(t, 0.7), (_interior(),))

    def test_exceptions(self, images):
        with pytest.raises(ConfigError, match=r"factor: expected a value in \[0, inf\], got -1"):
            contrast(images, -1)
        with pytest.raises(ShapeError, match=r"expected shape \(B, 3, H, W\), got \(1, 1, 64, 96\)"):
            contrast(images[:1, :1], 0.5)
