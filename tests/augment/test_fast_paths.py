"""The no-gradient CPU fast paths against the plain (differentiable) paths, kornia's ops and Pillow.

Each op picks its fast path when no gradient is recorded on the CPU (``fcndepth.augment._cpu.fused.eligible``);
an input that requires a gradient takes the plain torch / kornia path, so running both on the same values compares
the two. Channels-last batches (the layout ``torch.from_numpy(hwc).permute(0, 3, 1, 2)`` gives) are covered too.
"""

from __future__ import annotations

import functools
import io

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from kornia.augmentation import RandomRain, RandomSnow
from kornia.contrib import diamond_square
from PIL import Image

from fcndepth.augment._cpu.fused import eligible, map_checked, power_into
from fcndepth.augment.digital import jpeg, pixelate
from fcndepth.augment.noise import low_light, shot_noise
from fcndepth.augment.photometric import contrast, darken, gamma_correct
from fcndepth.augment.weather import FIELD_REDUCTION, fog, haze, plasma_field, rain, snow
from fcndepth.checks import check_image, memory_order_view
from fcndepth.errors import ShapeError


def _plain(op, image: torch.Tensor, *args):
    # The same op with a gradient to record: the plain path.
    with torch.enable_grad():
        return op(image.clone().requires_grad_(True), *args).detach()


def _layouts(images: torch.Tensor) -> list[torch.Tensor]:
    return [images.contiguous(), images.contiguous(memory_format=torch.channels_last)]


def _depth(images: torch.Tensor) -> torch.Tensor:
    h, w = images.shape[-2:]
    depth = torch.linspace(80.0, 3.0, h)[:, None].expand(images.shape[0], 1, h, w).clone()
    depth[:, :, :2] = 0  # sky without depth
    return depth


class TestHelpers:
    def test_eligible(self, images):
        assert eligible(images, 0.5)
        assert not eligible(images.clone().requires_grad_(True))
        assert not eligible(images, torch.tensor([0.5, 0.5, 0.5], requires_grad=True))
        assert not eligible(images[:0]) and not eligible(images.numpy())
        with torch.no_grad():
            assert eligible(images.clone().requires_grad_(True))

    def test_power_into_matches_float64(self):
        x = torch.cat([torch.tensor([0.0, 1.0, 1e-6]), torch.linspace(0, 1, 1001)])
        for exponent in (0.3, 0.5, 1.0, 1.5, 1.75, 2.0, 2.2, 3.0):
            got = power_into(x, exponent, torch.empty_like(x)).double()
            assert float((got - x.double() ** exponent).abs().max()) < 2e-7, exponent
        per_image = torch.tensor([1.5, 2.5]).view(2, 1)
        pair = torch.stack([x, x])
        assert torch.allclose(power_into(pair, per_image, torch.empty_like(pair)), pair**per_image, atol=2e-7)

    def test_map_checked(self, images):
        peaks: list[float] = []

        def step(im: torch.Tensor, out: torch.Tensor, i: int, peak: torch.Tensor) -> None:
            out.copy_(im * 2 - 1)
            peaks.append(float(peak))

        for x in _layouts(images):
            peaks.clear()
            assert torch.equal(map_checked(x, step), x * 2 - 1) and peaks == x.amax((1, 2, 3)).tolist()
        bad = images.clone()
        bad[1, 2, 3, 4] = 1.5
        for x in (bad, bad.contiguous(memory_format=torch.channels_last)):
            for check in (check_image, lambda t: map_checked(t, lambda *a: None)):
                with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[0, 1.5\]"):
                    check(x)
        bad[0, 0, 0, 0] = float("nan")
        with pytest.raises(ShapeError, match=r"expected values in \[0, 1\]"):
            map_checked(bad, lambda *a: None)

    def test_memory_order_view(self, images):
        cl = images.contiguous(memory_format=torch.channels_last)
        assert memory_order_view(cl).is_contiguous() and memory_order_view(cl).shape == (3, 64, 96, 3)
        assert memory_order_view(images.contiguous()).shape == images.shape


class TestPointwise:
    @pytest.mark.parametrize(("gain", "gamma"), [(0.4, 1.5), (0.8, 1.1), (0.2, 2.0), (1.0, 0.6)])
    def test_darken_and_gamma_equal_kornia_path(self, images, gain, gamma):
        for x in _layouts(images):
            assert float((darken(x, gain, gamma) - _plain(darken, x, gain, gamma)).abs().max()) < 2e-7
            assert float((gamma_correct(x, gamma) - _plain(gamma_correct, x, gamma)).abs().max()) < 2e-7

    def test_per_image_parameters(self, images):
        gain, gamma = torch.tensor([0.2, 0.4, 0.9]), torch.tensor([2.0, 1.5, 1.1])
        assert torch.allclose(darken(images, gain, gamma), _plain(darken, images, gain, gamma), atol=2e-7)
        assert torch.allclose(gamma_correct(images, gamma), _plain(gamma_correct, images, gamma), atol=2e-7)

    def test_contrast_haze_fog(self, images):
        field = plasma_field(3, 64, 96, 0.5, images, torch.Generator().manual_seed(0))
        for x in _layouts(images):
            assert torch.equal(contrast(x, 0.3), _plain(contrast, x, 0.3))
            depth = _depth(x)
            assert torch.equal(haze(x, depth, 0.02, 0.8), _plain(haze, x, depth, 0.02, 0.8))
            assert float((fog(x, field, 2.5) - _plain(fog, x, field, 2.5)).abs().max()) < 3e-7

    def test_plasma_field_equals_kornia_default(self, images):
        h, w = 64, 96
        small = (-(-h // FIELD_REDUCTION), -(-w // FIELD_REDUCTION))
        draw = functools.partial(torch.rand, generator=torch.Generator().manual_seed(4))
        ref = diamond_square((3, 1, *small), roughness=0.6, random_fn=draw, normalize_range=(0.0, 1.0))
        ref = F.interpolate(ref, size=(h, w), mode="bilinear", align_corners=False).clamp(0.0, 1.0)
        field = plasma_field(3, h, w, 0.6, images, torch.Generator().manual_seed(4))
        assert float((field - ref).abs().max()) < 1e-6

    def test_range_errors_on_the_fast_path(self, images):
        bad = images.clone()
        bad[0, 0, 0, 0] = -0.5
        for op in (lambda t: darken(t, 0.4, 1.5), lambda t: fog(t, torch.zeros_like(t[:, :1]), 1.0),
                   lambda t: jpeg(t, 20), lambda t: snow(t, 0.3, 2.0), lambda t: pixelate(t, 0.5),
                   lambda t: haze(t, _depth(t), 0.02), lambda t: rain(t, 10, 5, 1), lambda t: contrast(t, 0.5)):
            with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[-0.5, 1\]"):
                op(bad)
        bad[0, 0, 0, 0] = float("nan")
        for op in (lambda t: darken(t, 0.4, 1.5), lambda t: jpeg(t, 20), lambda t: snow(t, 0.3, 2.0)):
            with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[nan, nan\]"):
                op(bad)

    @pytest.mark.parametrize("op", [
        lambda t: darken(t, 0.4, 1.5), lambda t: gamma_correct(t, 2.0), lambda t: contrast(t, 0.5),
        lambda t: fog(t, torch.zeros_like(t[:, :1], dtype=torch.float32), 1.0), lambda t: jpeg(t, 20),
        lambda t: snow(t, 0.3, 2.0), lambda t: pixelate(t, 0.5), lambda t: haze(t, _depth(t).float(), 0.02),
        lambda t: rain(t, 10, 5, 1), lambda t: shot_noise(t, 12.0), lambda t: low_light(t, 0.4, 1.5, 100.0, 0.01)])
    def test_layout_errors_before_the_fast_path(self, images, op):
        # The op checks shape and dtype at its top; the engine only checks the range, in its own pass.
        with pytest.raises(ShapeError, match=r"image: expected a float image in \[0, 1\], got dtype torch.uint8"):
            op((images * 255).to(torch.uint8))
        with pytest.raises(ShapeError, match=r"image: expected shape \(B, 3, H, W\), got \(3, 1, 64, 96\)"):
            op(images[:, :1])


class TestNoise:
    def test_shot_noise_and_low_light_bit_for_bit(self, images):
        def gen() -> torch.Generator:
            return torch.Generator().manual_seed(5)

        assert torch.equal(shot_noise(images, 12, gen()), _plain(lambda t: shot_noise(t, 12, gen()), images))
        args = (0.4, 1.5, 100.0, 0.015)
        assert torch.equal(low_light(images, *args, gen()), _plain(lambda t: low_light(t, *args, gen()), images))


class TestJpeg:
    @pytest.mark.parametrize("quality", [1, 7, 15, 25, 75, 100])
    def test_equals_pillow_round_trip(self, frames_uint8, images, quality):
        ref = []
        for frame in frames_uint8:
            buf = io.BytesIO()
            Image.fromarray(frame).save(buf, "JPEG", quality=quality)
            ref.append(np.asarray(Image.open(buf).convert("RGB")))
        expected = torch.from_numpy(np.stack(ref)).permute(0, 3, 1, 2).float() / 255
        for x in _layouts(images):
            assert torch.equal(jpeg(x, quality), expected)
        odd = images[:1, :, :37, :53]  # sizes off the 16 px grid, non-contiguous
        buf = io.BytesIO()
        Image.fromarray(frames_uint8[0][:37, :53]).save(buf, "JPEG", quality=quality)
        odd_ref = torch.from_numpy(np.asarray(Image.open(buf).convert("RGB")).copy()).permute(2, 0, 1) / 255
        assert torch.equal(jpeg(odd, quality)[0], odd_ref)

    def test_per_image_qualities_and_fractional_quality(self, images):
        q = torch.tensor([10.0, 40.0, 90.0])
        out = jpeg(images, q)
        for i in range(3):
            assert torch.equal(out[i], jpeg(images[i : i + 1], float(q[i]))[0])
        # A fractional quality has no libjpeg equivalent: kornia's codec, as on the differentiable path.
        assert torch.equal(jpeg(images, 17.5), _plain(jpeg, images, 17.5))


class TestPixelate:
    @pytest.mark.parametrize("factor", [0.6, 0.5, 0.4, 0.3, 0.25, 0.77])
    def test_equals_matrix_path(self, images, factor):
        for x in _layouts(images):
            assert float((pixelate(x, factor) - _plain(pixelate, x, factor)).abs().max()) < 1e-6


class TestRainSnow:
    @pytest.mark.parametrize(("drops", "height", "width"), [(250, 8, 1), (400, 24, 3), (60, 5, -4), (30, 3, 0),
                                                            (20, 63, 95), (20, 1, -95)])
    def test_rain_equals_kornia(self, images, drops, height, width):
        for x in _layouts(images):
            out = rain(x, drops, height, width, torch.Generator().manual_seed(2))
            params = {
                "number_of_drops_factor": torch.full((3,), drops, dtype=torch.long),
                "coordinates_factor": torch.rand(3, drops, 2, generator=torch.Generator().manual_seed(2)),
                "drop_height_factor": torch.full((3,), height, dtype=torch.long),
                "drop_width_factor": torch.full((3,), width, dtype=torch.long),
            }
            assert torch.equal(out, RandomRain(p=1.0).apply_transform(x, params, {}).clamp(0.0, 1.0))

    @pytest.mark.parametrize(("coefficient", "brightness"),
                             [(0.1, 1.5), (0.3, 2.5), (0.5, 3.5), (1.0, 1.0), (0.9, 9.0)])
    def test_snow_equals_kornia(self, images, coefficient, brightness):
        special = images.clone()
        special[:, :, :2] = 0.0  # black
        special[:, :, 2:4] = 0.25  # grey
        special[:, :, 4:6] = 1.0  # white
        for x in _layouts(special):
            params = {"snow_coefficient": torch.full((3,), coefficient), "brightness": torch.full((3,), brightness)}
            ref = RandomSnow(p=1.0).apply_transform(x, params, {})
            assert float((snow(x, coefficient, brightness) - ref).abs().max()) < 2e-6
