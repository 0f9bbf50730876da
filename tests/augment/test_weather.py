"""Haze against the scattering formula in numpy, fog against ImageNet-C's formula, rain and snow via kornia.

The tests against the formulas run on every ``device`` (tests/augment/conftest.py).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from fcndepth.augment.weather import Fog, Haze, Rain, Snow, fog, haze, plasma_field, rain, snow
from fcndepth.errors import ConfigError, ShapeError
from tests.augment.conftest import to_numpy


def _depth(images: torch.Tensor) -> torch.Tensor:
    # A plausible road-scene depth: near at the bottom, far at the top (metres).
    h, w = images.shape[-2:]
    rows = torch.linspace(80.0, 3.0, h)[:, None].expand(h, w)
    return rows.expand(images.shape[0], 1, h, w).clone()


class TestHaze:
    @pytest.mark.parametrize(("beta", "airlight"), [(0.005, 0.8), (0.08, 0.6)])
    def test_matches_numpy(self, images, beta, airlight, device):
        d = _depth(images)
        t = np.exp(-beta * d.numpy().transpose(0, 2, 3, 1))
        ref = to_numpy(images) * t + airlight * (1 - t)
        assert np.abs(to_numpy(haze(images.to(device), d.to(device), beta, airlight)) - ref).max() < 1e-6

    def test_invalid_depth_is_far(self, images):
        d = _depth(images)
        d[:, :, 0, :] = 0  # e.g. sky without depth
        out = haze(images, d, 0.02, 0.7)
        assert torch.allclose(out[:, :, 0, :], torch.full_like(out[:, :, 0, :], 0.7))

    def test_module_and_gradcheck(self, images):
        d = _depth(images)
        assert torch.equal(Haze(0.02)(images, d), haze(images, d, 0.02))
        x = (torch.rand(1, 3, 5, 6, dtype=torch.float64) * 0.6 + 0.2).requires_grad_(True)
        dd = (torch.rand(1, 1, 5, 6, dtype=torch.float64) * 50 + 1).requires_grad_(True)
        beta = torch.tensor([0.03], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda a, b, c: haze(a, b, c), (x, dd, beta))

    def test_exceptions(self, images):
        with pytest.raises(ShapeError, match=r"haze needs a dense depth map \(B, 1, H, W\) in metres, got None"):
            haze(images, None, 0.01)
        sparse = torch.zeros(3, 1, 64, 96)
        sparse[:, :, ::10, ::10] = 20.0
        with pytest.raises(ShapeError, match=r"at least 95% valid pixels per image\), got 1.1% valid in image 0"):
            haze(images, sparse, 0.01)
        with pytest.raises(ShapeError, match=r"depth: expected shape \(3, 1, 64, 96\), got \(3, 1, 32, 96\)"):
            haze(images, _depth(images)[:, :, :32], 0.01)


class TestFog:
    def test_matches_imagenet_c_formula(self, images, device):
        x = images.to(device)
        field = plasma_field(3, 64, 96, 0.5, x, torch.Generator(device=device).manual_seed(0))
        assert field.device == x.device
        f = to_numpy(field)
        peak = to_numpy(images).max(axis=(1, 2, 3), keepdims=True)
        ref = np.clip((to_numpy(images) + 2.0 * f) * peak / (peak + 2.0), 0, 1)
        assert np.abs(to_numpy(fog(x, field, 2.0)) - ref).max() < 1e-6
        assert torch.equal(Fog(2.0)(x, field), fog(x, field, 2.0))

    def test_field_range_and_determinism(self, images):
        a = plasma_field(2, 64, 96, 0.5, images, torch.Generator().manual_seed(1))
        b = plasma_field(2, 64, 96, 0.5, images, torch.Generator().manual_seed(1))
        assert torch.equal(a, b) and a.shape == (2, 1, 64, 96)
        assert float(a.min()) >= 0 and float(a.max()) <= 1
        assert not torch.equal(a[0], a[1])


class TestRainSnow:
    def test_rain_draws_streaks_deterministically(self, images, device):
        x = images.to(device)

        def gen() -> torch.Generator:
            return torch.Generator(device=device).manual_seed(0)

        a = rain(x, 50, 8, 1, gen())
        assert torch.equal(a, rain(x, 50, 8, 1, gen()))
        changed = (a != x).any(1)
        assert 0 < float(changed.float().mean()) < 0.2
        # Streak pixels carry kornia's drop value 200/255.
        assert torch.allclose(a[:, 0][changed], torch.tensor(200 / 255, device=device))
        assert torch.equal(Rain(50, 8, 1)(x, gen()), a)

    def test_rain_exceptions(self, images):
        with pytest.raises(ConfigError, match=r"drop_height_px: expected a value in \[1, 63\], got 64"):
            rain(images, 10, 64, 1)

    def test_snow_brightens_dark_pixels_only(self, images, device):
        out = snow(images.to(device), 0.4, 2.0).cpu()
        assert torch.equal(Snow(0.4, 2.0)(images.to(device)).cpu(), out)
        lightness = (images.amax(1) + images.amin(1)) / 2
        dark = lightness < 0.4 - 1e-3
        bright = lightness > 0.4 + 1e-3
        assert torch.allclose(out.permute(0, 2, 3, 1)[bright], images.permute(0, 2, 3, 1)[bright], atol=1e-5)
        new_l = (out.amax(1) + out.amin(1)) / 2
        assert torch.allclose(new_l[dark], (2 * lightness[dark]).clamp(max=1), atol=1e-4)


def test_the_benchmark_fog_reference_grows_a_fractal_per_image():
    """The per-image numpy fog reference of task=bench_corruptions: a diamond-square field in [0, 1], seeded,
    fresh for each image, rougher with a larger roughness."""
    from fcndepth.speed.references import plasma_numpy

    a = plasma_numpy(94, 311, 0.5, np.random.default_rng(0))
    assert a.shape == (94, 311) and a.dtype == np.float32 and a.min() == 0.0 and a.max() == 1.0
    assert np.array_equal(a, plasma_numpy(94, 311, 0.5, np.random.default_rng(0)))
    rng = np.random.default_rng(1)
    assert not np.array_equal(plasma_numpy(94, 311, 0.5, rng), plasma_numpy(94, 311, 0.5, rng))

    def roughness(f):
        return np.abs(np.diff(f, axis=1)).mean()

    smooth = np.mean([roughness(plasma_numpy(64, 64, 0.4, np.random.default_rng(s))) for s in range(5)])
    rough = np.mean([roughness(plasma_numpy(64, 64, 0.8, np.random.default_rng(s))) for s in range(5)])
    assert rough > 2 * smooth


class TestSmallConvolutions:
    """The fog field's oneDNN switch: scoped to the CPU and to its body, and the field it gives is oneDNN's."""

    def test_scoped_and_restored(self) -> None:
        from fcndepth.augment._cpu import small_convolutions

        before = torch.backends.mkldnn.enabled
        with small_convolutions(torch.device("cpu")):
            assert torch.backends.mkldnn.enabled is False
        assert torch.backends.mkldnn.enabled == before
        with pytest.raises(RuntimeError, match="inside"), small_convolutions(torch.device("cpu")):
            raise RuntimeError("inside")
        assert torch.backends.mkldnn.enabled == before
        with small_convolutions(torch.device("meta")):  # not the CPU: left as it is
            assert torch.backends.mkldnn.enabled == before

    def test_the_field_matches_onednns(self) -> None:
        from kornia.contrib import diamond_square

        from fcndepth.augment._cpu import small_convolutions

        def grow() -> torch.Tensor:
            draw = functools.partial(torch.rand, generator=torch.Generator().manual_seed(5))
            return diamond_square((2, 1, 33, 97), roughness=0.5, random_fn=draw, normalize_range=(0.0, 1.0))

        with_onednn = grow()
        with small_convolutions(torch.device("cpu")):
            without = grow()
        torch.testing.assert_close(without, with_onednn, rtol=0, atol=1e-6)
