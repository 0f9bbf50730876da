"""Blur ops against Pillow and scipy.ndimage on real image crops; gradients, batches, modules, errors.

The tests against scipy run on every ``device`` (tests/augment/conftest.py): the CPU with its OpenCV engine, the
CPU on the plain torch path, and CUDA where there is one.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.ndimage as ndi
import torch
from PIL import Image, ImageFilter

from fcndepth.augment._cpu.blur import gaussian_blur_eligible
from fcndepth.augment._cpu.planes import TILE_AREA, kernel_tiles
from fcndepth.augment.blur import (
    DefocusBlur,
    GaussianBlur,
    MotionBlur,
    decimation_step,
    defocus_blur,
    disk_kernel,
    gaussian_blur,
    gaussian_kernel1d,
    motion_blur,
    motion_kernel,
)
from fcndepth.errors import ConfigError, ShapeError
from tests.augment.conftest import to_numpy


class TestGaussianBlur:
    @pytest.mark.parametrize("radius", [0.5, 1.0, 2.0, 2.9])
    def test_matches_scipy_exactly_below_3px(self, images, radius, device):
        # scipy's gaussian_filter samples the same kernel (truncate 4): agreement to float32 rounding.
        assert decimation_step(radius) == 1
        out = to_numpy(gaussian_blur(images.to(device), radius))
        ref = ndi.gaussian_filter(to_numpy(images), (0, radius, radius, 0), mode="nearest", truncate=4.0)
        assert np.abs(out - ref).max() < 1e-5

    @pytest.mark.parametrize("radius", [3.0, 4.0, 6.0, 10.0, 17.0])
    @pytest.mark.parametrize("grad", [False, True])
    def test_reduced_resolution_within_tolerance(self, images, radius, grad, device):
        # Stated tolerance of the reduced-resolution path against the exact blur: max 1.5/255, mean 0.1/255.
        # It runs with a gradient, off the CPU, and on the CPU from OPENCV_EXACT_BELOW_PX.
        assert decimation_step(radius) > 1
        x = images.to(device).clone().requires_grad_(grad)
        out = to_numpy(gaussian_blur(x, radius).detach())
        ref = ndi.gaussian_filter(to_numpy(images), (0, radius, radius, 0), mode="nearest", truncate=4.0)
        err = np.abs(out - ref)
        assert err.max() <= 1.5 / 255 and err.mean() <= 0.1 / 255
        if gaussian_blur_eligible(x, radius):
            assert err.max() < 1e-5  # the CPU engine (OpenCV) is exact there

    @pytest.mark.parametrize("border", ["replicate", "reflect"])
    def test_opencv_path_is_exact_in_float64(self, images, border):
        x = images.double()
        out = to_numpy(gaussian_blur(x, 2.5, border_type=border))
        mode = "nearest" if border == "replicate" else "mirror"
        ref = np.clip(ndi.gaussian_filter(to_numpy(x), (0, 2.5, 2.5, 0), mode=mode, truncate=4.0), 0, 1)
        assert np.abs(out - ref).max() < 1e-12
        bad = images.clone()
        bad[0, 1, 2, 3] = 1.5
        with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[.*, 1\.5\]"):
            gaussian_blur(bad, 2.5)

    def test_reflect_matches_scipy_mirror(self, images):
        out = to_numpy(gaussian_blur(images, 2.0, border_type="reflect"))
        ref = ndi.gaussian_filter(to_numpy(images), (0, 2.0, 2.0, 0), mode="mirror", truncate=4.0)
        assert np.abs(out - ref).max() < 1e-5

    @pytest.mark.parametrize("radius", [1.0, 3.0, 10.0])
    def test_matches_pillow(self, frames_uint8, images, radius):
        # Pillow approximates the Gaussian by three extended box passes and rounds to 8 bits; stated tolerance:
        # mean |diff| <= 2/255 and 99th percentile <= 16/255 (the box approximation differs most at strong edges).
        out = to_numpy(gaussian_blur(images, radius))
        ref = np.stack([np.asarray(Image.fromarray(f).filter(ImageFilter.GaussianBlur(radius))) for f in frames_uint8])
        err = np.abs(out - ref / 255.0)
        assert err.mean() <= 2 / 255
        assert np.quantile(err, 0.99) <= 16 / 255

    def test_kernel_truncation_negligible(self):
        # The weight the truncated tails drop is erfc(4/sqrt(2)) = 6.3e-5 of the continuous Gaussian.
        k = gaussian_kernel1d(10.0)
        assert k.numel() == 81 and abs(float(k.sum()) - 1) < 1e-12
        full = np.exp(-0.5 * (np.arange(-400, 401) / 10.0) ** 2)
        kept = full[400 - 40 : 400 + 41].sum() / full.sum()
        assert 1 - kept < 7e-5

    def test_radius_zero_is_identity(self, images):
        assert torch.equal(gaussian_blur(images, 0.0), images)

    def test_cardinality_and_dtype(self):
        x = torch.rand(2, 3, 17, 150, dtype=torch.float64)
        out = gaussian_blur(x, 2.5)
        assert out.shape == x.shape and out.dtype == torch.float64

    def test_batch_matches_single(self, images):
        out = gaussian_blur(images, 3.0)
        for i in range(images.shape[0]):
            assert torch.allclose(out[i : i + 1], gaussian_blur(images[i : i + 1], 3.0), atol=1e-6)

    def test_noncontiguous(self, images):
        x = images.transpose(-1, -2).contiguous().transpose(-1, -2)
        assert not x.is_contiguous()
        assert torch.allclose(gaussian_blur(x, 2.0), gaussian_blur(images, 2.0), atol=1e-6)

    def test_module_equals_functional(self, images):
        assert torch.equal(GaussianBlur(3.0)(images), gaussian_blur(images, 3.0))

    @pytest.mark.parametrize("radius", [1.3, 3.5])
    def test_gradcheck(self, radius):
        # 3.5 px takes the reduced-resolution path (exact samples every 2 px, cubic interpolation).
        x = (torch.rand(1, 3, 7, 9, dtype=torch.float64) * 0.6 + 0.2).requires_grad_(True)
        assert torch.autograd.gradcheck(lambda t: gaussian_blur(t, radius), (x,), fast_mode=True)

    def test_exceptions(self, images):
        with pytest.raises(ShapeError, match=r"expected a float image in \[0, 1\], got dtype torch.uint8"):
            gaussian_blur((images * 255).to(torch.uint8), 1.0)
        with pytest.raises(ShapeError, match=r"expected values in \[0, 1\], got range"):
            gaussian_blur(images * 2, 1.0)
        with pytest.raises(ShapeError, match=r"expected shape \(B, 3, H, W\), got \(3, 64, 96\)"):
            gaussian_blur(images[0], 1.0)
        with pytest.raises(ConfigError, match=r"radius_px: expected a value in \[0, inf\], got -1"):
            gaussian_blur(images, -1)
        with pytest.raises(ConfigError, match="border_type: expected one of"):
            gaussian_blur(images, 1.0, border_type="wrap")


class TestMotionBlur:
    @pytest.mark.parametrize(("length", "angle"), [(5, 0.0), (9, 30.0), (15, -45.0), (31, 12.0), (21, 90.0)])
    def test_matches_scipy_correlate(self, images, length, angle, device):
        kernel = motion_kernel(length, angle, torch.float64, torch.device("cpu")).numpy()
        out = to_numpy(motion_blur(images.to(device), length, angle))
        ref = ndi.correlate(to_numpy(images), kernel[None, :, :, None], mode="nearest")
        assert np.abs(out - ref).max() < 1e-5

    def test_horizontal_kernel_is_a_line(self):
        k = motion_kernel(5, 0.0, torch.float64, torch.device("cpu"))
        expected = np.zeros((5, 5))
        expected[2] = 0.2
        assert np.allclose(k.numpy(), expected)

    def test_length_one_is_identity_and_module(self, images):
        assert torch.equal(motion_blur(images, 1), images)
        assert torch.equal(MotionBlur(9, 20.0)(images), motion_blur(images, 9, 20.0))

    def test_gradcheck(self):
        x = torch.rand(1, 3, 8, 8, dtype=torch.float64) * 0.5 + 0.25
        x.requires_grad_(True)
        assert torch.autograd.gradcheck(lambda t: motion_blur(t, 5, 30.0), (x,), fast_mode=True)


class TestDefocusBlur:
    def test_disk_kernel_matches_numpy(self):
        k = disk_kernel(4.0, 0.0, torch.float64, torch.device("cpu")).numpy()
        yy, xx = np.mgrid[-4:5, -4:5]
        disk = (xx**2 + yy**2 <= 16).astype(float)
        assert np.allclose(k, disk / disk.sum())

    @pytest.mark.parametrize(("radius", "alias"), [(3.0, 0.1), (6.0, 0.5), (10.0, 0.5), (2.5, 1.0), (4.0, 0.0),
                                                   (8.0, 0.0)])
    def test_matches_scipy_correlate(self, images, radius, alias, device):
        kernel = disk_kernel(radius, alias, torch.float64, torch.device("cpu")).numpy()
        out = to_numpy(defocus_blur(images.to(device), radius, alias))
        ref = ndi.correlate(to_numpy(images), kernel[None, :, :, None], mode="nearest")
        assert np.abs(out - ref).max() < 1e-5

    def test_module_equals_functional(self, images):
        assert torch.equal(DefocusBlur(4.0)(images), defocus_blur(images, 4.0))

    def test_gradcheck(self):
        x = torch.rand(1, 3, 10, 12, dtype=torch.float64) * 0.5 + 0.25
        x.requires_grad_(True)
        assert torch.autograd.gradcheck(lambda t: defocus_blur(t, 2.0, 0.5), (x,), fast_mode=True)


class TestOpenCVPlanes:
    """The CPU no-gradient engine (OpenCV per plane, tiled kernels, disk by running sums) against scipy in float64
    with both border rules, and against the differentiable torch path."""

    @pytest.mark.parametrize("layout", [torch.contiguous_format, torch.channels_last])
    @pytest.mark.parametrize("border", ["replicate", "reflect"])
    @pytest.mark.parametrize(("op", "args"), [(motion_blur, (7, 20.0)), (motion_blur, (25, -33.0)),
                                              (defocus_blur, (3.0, 0.1)), (defocus_blur, (7.5, 0.5)),
                                              (defocus_blur, (6.0, 0.0)), (gaussian_blur, (2.5,))])
    def test_float64_equals_scipy(self, images, border, op, args, layout):
        x = images.double().contiguous(memory_format=layout)
        if op is gaussian_blur:
            g = gaussian_kernel1d(args[0]).numpy()
            kernel = np.outer(g, g)
        else:
            kernel = (motion_kernel(*args, torch.float64, torch.device("cpu")) if op is motion_blur
                      else disk_kernel(*args, torch.float64, torch.device("cpu"))).numpy()
        result = op(x, *args, border_type=border)
        assert result.is_contiguous(memory_format=layout), "the engine keeps the batch's memory layout"
        out = to_numpy(result)
        mode = "nearest" if border == "replicate" else "mirror"
        ref = np.clip(ndi.correlate(to_numpy(x), kernel[None, :, :, None], mode=mode), 0, 1)
        assert np.abs(out - ref).max() < 1e-12

    @pytest.mark.parametrize(("op", "args"), [(motion_blur, (15, 40.0)), (defocus_blur, (6.0, 0.5)),
                                              (gaussian_blur, (2.0,))])
    @pytest.mark.parametrize("layout", [torch.contiguous_format, torch.channels_last])
    def test_equals_the_differentiable_path(self, images, op, args, layout):
        fast = op(images.contiguous(memory_format=layout), *args)
        slow = op(images.clone().requires_grad_(True), *args)
        assert slow.requires_grad
        assert torch.allclose(fast, slow.detach(), atol=2e-6)

    @pytest.mark.parametrize("kernel", ["motion", "disk"])
    def test_tiles_cover_every_tap(self, kernel):
        if kernel == "motion":
            k = motion_kernel(31, 12.0, torch.float64, torch.device("cpu")).numpy()
        else:
            k = disk_kernel(10.0, 0.5, torch.float64, torch.device("cpu")).numpy()
        rebuilt = np.zeros_like(k)
        for r, c, tile in kernel_tiles(k):
            assert tile.size <= TILE_AREA
            assert np.any(tile[0] != 0) and np.any(tile[-1] != 0)  # cropped to its non-zeros
            assert np.any(tile[:, 0] != 0) and np.any(tile[:, -1] != 0)
            rebuilt[r:r + tile.shape[0], c:c + tile.shape[1]] += tile
        assert np.array_equal(rebuilt, k)

    def test_tiles_are_few(self):
        # A dense 13 x 14 block: two strips of 9 rows x 14 columns (126 taps each); 11 x 11 squares need four.
        assert len(kernel_tiles(np.ones((13, 14)))) == 2
        # A single tap anywhere: one 1 x 1 tile at that offset.
        k = np.zeros((21, 22))
        k[17, 3] = 2.0
        assert [(r, c, t.tolist()) for r, c, t in kernel_tiles(k)] == [(17, 3, [[2.0]])]

    @pytest.mark.parametrize(("op", "args"), [(motion_blur, (9, 30.0)), (motion_blur, (21, 10.0)),
                                              (defocus_blur, (3.0, 0.1)), (defocus_blur, (8.0, 0.5)),
                                              (motion_blur, (1,)), (defocus_blur, (0.0, 0.0))])
    def test_bad_input_is_named(self, images, op, args):
        low = images.clone()
        low[1, 0, 5, 7], low[0, 2, 0, 0] = -0.5, 1.0
        with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[-0\.5, 1\]"):
            op(low, *args)
        bad = images.clone()
        bad[1, 2, 3, 4] = float("nan")
        with pytest.raises(ShapeError, match=r"image: expected values in \[0, 1\], got range \[nan, nan\]"):
            op(bad, *args)
        with pytest.raises(ShapeError, match=r"got dtype torch.uint8"):
            op((images * 255).to(torch.uint8), *args)
        with pytest.raises(ShapeError, match=r"expected shape \(B, 3, H, W\)"):
            op(images[:, :2], *args)
