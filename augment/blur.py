"""Blur corruptions: Gaussian blur by radius, motion blur (length, angle), defocus blur (disk).

Gaussian blur follows Pillow's convention: ``ImageFilter.GaussianBlur(radius)`` uses ``radius`` as the standard
deviation, so ``blur_radius_px = sigma``. The kernel is the sampled Gaussian on ``[-r, r]`` with
``r = int(4 * sigma + 0.5)`` (scipy.ndimage's rule), normalised to sum 1: the dropped tails hold
``erfc(4 / sqrt(2)) = 6.3e-5`` of the weight, 60 times below one 8-bit level, so the result matches
``scipy.ndimage.gaussian_filter(mode="nearest")`` to float rounding (max 1e-5 in tests).
"""

from __future__ import annotations

import functools
import math

import torch
from kornia.filters import get_motion_kernel2d
from torch import nn

from fcndepth.augment._cpu import blur as _cpu
from fcndepth.augment._cpu.planes import eligible as _cpu_eligible
from fcndepth.augment.filtering import (
    AxisTile,
    apply_last_axis,
    apply_rows,
    axis_tiles,
    check_border_type,
    fft_filter2d,
    filter2d_auto,
    separable_filter,
)
from fcndepth.augment.params import check_layout, check_range
from fcndepth.checks import check_image

GAUSSIAN_TRUNCATE = 4.0
# Reduced-resolution blur: one exact sample every floor(sigma / this) pixels (see decimation_step).
DECIMATION_SIGMA_PER_STEP = 1.5
# Tiling of the banded matrix products (outputs per tile; see blur_tile).
BLUR_TILE_MIN = 32
BLUR_TILE_HALO = 2.0
UPSAMPLE_TILE_PER_STEP = 16
CUBIC_SUPPORT = 2


def gaussian_kernel1d(
    sigma: float, dtype: torch.dtype = torch.float64, device: torch.device | None = None
) -> torch.Tensor:
    """Return the normalised sampled Gaussian of standard deviation ``sigma`` on ``[-r, r]``, r = int(4 sigma + 0.5).

    ``sigma == 0`` gives the identity kernel ``[1]``.
    """
    sigma = check_range(sigma, "radius_px", 0.0)
    radius = int(GAUSSIAN_TRUNCATE * sigma + 0.5)
    if radius == 0:
        return torch.ones(1, dtype=dtype, device=device)
    offsets = torch.arange(-radius, radius + 1, dtype=torch.float64)
    k = torch.exp(-0.5 * (offsets / sigma) ** 2)
    return (k / k.sum()).to(dtype=dtype, device=device)


def decimation_step(radius_px: float) -> int:
    """Return the sampling step of the reduced-resolution Gaussian blur for ``radius_px`` (1 = full resolution).

    The blur is evaluated exactly every ``step`` pixels (and two steps past each border) and interpolated with
    Catmull-Rom cubics. With ``step = floor(sigma / 1.5)`` the result stays within 1.5/255 (max) and 0.1/255
    (mean) of the exact blur on real frames (tests/augment/test_blur.py); Pillow's own box approximation is
    typically 10-40 times further from it.
    """
    return max(1, int(radius_px / DECIMATION_SIGMA_PER_STEP))


def gaussian_blur(image: torch.Tensor, radius_px: float, border_type: str = "replicate") -> torch.Tensor:
    """Return ``image`` blurred by a Gaussian of standard deviation ``radius_px`` (Pillow's radius convention).

    Radii below 3 px are computed exactly at full resolution (tiled banded matrix products, agreeing with
    ``scipy.ndimage.gaussian_filter(mode="nearest")`` to float rounding). From 3 px the blur is evaluated exactly
    every :func:`decimation_step` pixels and interpolated by cubics, within 1.5/255 (max) and 0.1/255 (mean) of
    the exact result, at a cost that no longer grows with the radius. On a CPU batch without autograd, radii
    below 8 px (``_cpu.blur.OPENCV_EXACT_BELOW_PX``) are computed exactly on OpenCV's separable filter, plane by
    plane in threads (:mod:`fcndepth.augment._cpu.blur`), the input range checked in the same pass.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        radius_px: the Gaussian's standard deviation in pixels (Pillow's ``GaussianBlur(radius)``); 0 = identity.
        border_type: ``"replicate"`` (as Pillow and ImageNet-C) or ``"reflect"``.

    Returns:
        (B, 3, H, W) blurred image in [0, 1], differentiable with respect to ``image``.

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a negative radius or an unknown border type.

    Example:
        >>> out = gaussian_blur(torch.rand(2, 3, 32, 48), radius_px=3.0)
        >>> out.shape
        torch.Size([2, 3, 32, 48])
    """
    check_layout(image, "image")
    check_border_type(border_type)
    sigma = check_range(radius_px, "radius_px", 0.0)
    if int(GAUSSIAN_TRUNCATE * sigma + 0.5) == 0:
        check_image(image, "image")
        return image.clone()
    if _cpu.gaussian_blur_eligible(image, sigma):
        return _cpu.gaussian_blur(image, gaussian_kernel1d(sigma), border_type)
    check_image(image, "image")
    return gaussian_blur_unchecked(image, sigma, border_type, decimation_step(sigma))


def gaussian_blur_unchecked(image: torch.Tensor, sigma: float, border_type: str, step: int) -> torch.Tensor:
    """Return the Gaussian blur of ``image`` evaluated every ``step`` pixels and interpolated (no input checks)."""
    h, w = image.shape[-2:]
    tiles_w, spacing_w = blur_tiles(float(sigma), w, step, border_type, image.dtype, image.device)
    tiles_h, spacing_h = blur_tiles(float(sigma), h, step, border_type, image.dtype, image.device)
    out = apply_rows(apply_last_axis(image, tiles_w), tiles_h)
    if step > 1:
        # Cubic interpolation back to full size, as two more banded products (torch's upsample is far slower);
        # cubics overshoot a little, so the last product clamps to [0, 1].
        up_h = upsample_tiles(h, out.shape[-2], spacing_h, step, image.dtype, image.device)
        up_w = upsample_tiles(w, out.shape[-1], spacing_w, step, image.dtype, image.device)
        out = apply_last_axis(apply_rows(out, up_h), up_w, clamp_unit=True)
    return out


@functools.lru_cache(maxsize=128)
def blur_tiles(sigma: float, n: int, step: int, border_type: str, dtype: torch.dtype, device: torch.device
               ) -> tuple[list[AxisTile], float]:
    """Return the tiles of one axis of the Gaussian blur sampled every ``step`` pixels, and the sample spacing.

    Cached: a sweep blurs every batch with the same few radii and sizes, and building the matrices costs about
    as much as applying them (docs/performance.md).
    """
    radius = int(GAUSSIAN_TRUNCATE * sigma + 0.5)
    if step > 1:
        count = 1 + math.ceil((n - 1) / step)
        spacing = (n - 1) / (count - 1)
        # Samples run `support` steps past both ends (blur of the border-extended image), so that the
        # interpolation back never reads a replicated sample.
        positions = spacing * torch.arange(-CUBIC_SUPPORT, count + CUBIC_SUPPORT, dtype=torch.float64)
    else:
        spacing, positions = 1.0, torch.arange(n, dtype=torch.float64)
    # Taps normalised to sum 1 at each output (the sampled, normalised kernel of scipy and ImageNet-C), less
    # 1e-6 so that float rounding cannot push a blurred [0, 1] image above 1 (far below one 8-bit level).
    tiles = axis_tiles(_gaussian(sigma), radius, n, positions, border_type, blur_tile(radius, step), dtype, device,
                       row_sum=1 - 1e-6)
    return tiles, spacing


@functools.lru_cache(maxsize=128)
def upsample_tiles(n: int, n_samples: int, spacing: float, step: int, dtype: torch.dtype, device: torch.device
                   ) -> list[AxisTile]:
    """Return the tiles of the Catmull-Rom interpolation from ``n_samples`` samples back to ``n`` pixels (cached)."""
    positions = torch.arange(n, dtype=torch.float64) / spacing + CUBIC_SUPPORT
    return axis_tiles(catmull_rom, CUBIC_SUPPORT, n_samples, positions, "replicate", UPSAMPLE_TILE_PER_STEP * step,
                      dtype, device)


def blur_tile(radius: int, step: int) -> int:
    """Return the outputs per tile of a blur pass: the band matrix computes (tile * step + 2r) taps per output,
    of which 2r + 1 are non-zero, so small tiles waste less; too small and the matrix products get inefficient."""
    return max(BLUR_TILE_MIN, math.ceil(BLUR_TILE_HALO * 2 * radius / step))


def catmull_rom(offset: torch.Tensor) -> torch.Tensor:
    """Return Keys' cubic convolution weights with a = -0.5 (Catmull-Rom): third-order accurate interpolation."""
    t = offset.abs()
    near = 1.5 * t**3 - 2.5 * t**2 + 1
    far = -0.5 * t**3 + 2.5 * t**2 - 4 * t + 2
    return torch.where(t <= 1, near, torch.where(t < 2, far, torch.zeros_like(t)))


def _gaussian(sigma: float):
    return lambda offset: torch.exp(-0.5 * (offset / sigma) ** 2)


def motion_kernel(length_px: int, angle_deg: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Return the (K, K) motion-blur kernel of kornia (a centred line of ``length_px`` at ``angle_deg``), K odd.

    Cached (both frames of a pair, and presets, ask for the same kernel); treat the result as read-only.
    """
    return _motion_kernel(int(check_range(length_px, "length_px", 1.0)), float(angle_deg), dtype, device)


@functools.lru_cache(maxsize=64)
def _motion_kernel(length: int, angle_deg: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    size = length if length % 2 == 1 else length + 1
    angle = torch.tensor([float(angle_deg)], dtype=torch.float64)
    kernel = get_motion_kernel2d(size, angle, direction=torch.tensor([0.0], dtype=torch.float64), mode="bilinear")
    return kernel[0].to(dtype=dtype, device=device)


def motion_blur(
    image: torch.Tensor, length_px: int, angle_deg: float = 0.0, border_type: str = "replicate"
) -> torch.Tensor:
    """Return ``image`` blurred along a straight line of ``length_px`` pixels at ``angle_deg`` (camera shake).

    The kernel is kornia's ``get_motion_kernel2d`` (a centred line, bilinear rotation, sum 1). On a CPU batch
    without autograd it runs on OpenCV's direct filter over the kernel's non-zero taps, tiled
    (:mod:`fcndepth.augment._cpu.blur`); otherwise kornia's ``filter2d`` for short kernels and the FFT for long ones.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        length_px: length of the blur line in pixels (1 = identity; even lengths are rounded up to odd).
        angle_deg: direction of motion, degrees counter-clockwise from the image's x axis.
        border_type: ``"replicate"`` or ``"reflect"``.

    Returns:
        (B, 3, H, W) blurred image.

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a length below 1 or an unknown border type.
    """
    check_layout(image, "image")
    check_border_type(border_type)
    if int(check_range(length_px, "length_px", 1.0)) == 1:
        check_image(image, "image")
        return image.clone()
    kernel = motion_kernel(length_px, angle_deg, image.dtype, image.device)
    if _cpu_eligible(image):
        return _cpu.motion_blur(image, kernel, border_type)
    check_image(image, "image")
    return filter2d_auto(image, kernel, border_type).clamp(0.0, 1.0)


def disk_kernel(
    radius_px: float, alias_sigma_px: float, dtype: torch.dtype, device: torch.device
) -> torch.Tensor:
    """Return the normalised disk ``x^2 + y^2 <= r^2`` smoothed by a Gaussian of ``alias_sigma_px`` (ImageNet-C)."""
    radius = check_range(radius_px, "radius_px", 0.0)
    alias = check_range(alias_sigma_px, "alias_sigma_px", 0.0)
    half = max(math.ceil(radius), 1) + int(GAUSSIAN_TRUNCATE * alias + 0.5)
    coords = torch.arange(-half, half + 1, dtype=torch.float64)
    yy, xx = torch.meshgrid(coords, coords, indexing="ij")
    disk = ((xx**2 + yy**2) <= radius**2).to(torch.float64)
    if alias > 0:
        g = gaussian_kernel1d(alias)
        disk = separable_filter(disk[None, None], g, g, "replicate")[0, 0] if g.numel() > 1 else disk
    disk = disk / disk.sum()
    return disk.to(dtype=dtype, device=device)


def defocus_blur(
    image: torch.Tensor, radius_px: float, alias_sigma_px: float = 0.5, border_type: str = "replicate"
) -> torch.Tensor:
    """Return ``image`` blurred by an out-of-focus disk of ``radius_px`` (ImageNet-C's defocus blur).

    On a CPU batch without autograd: OpenCV's direct filter for kernels up to 11×11, else the disk's rows as
    running sums plus the separable edge smoothing (:mod:`fcndepth.augment._cpu.blur`); otherwise the FFT.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        radius_px: disk radius in pixels (0 = identity).
        alias_sigma_px: standard deviation of the Gaussian that smooths the disk's edge (ImageNet-C's alias blur).
        border_type: ``"replicate"`` or ``"reflect"``.

    Returns:
        (B, 3, H, W) blurred image.

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a negative radius or alias sigma, or an unknown border type.
    """
    check_layout(image, "image")
    check_border_type(border_type)
    radius = check_range(radius_px, "radius_px", 0.0)
    alias = check_range(alias_sigma_px, "alias_sigma_px", 0.0)
    if radius == 0 and alias == 0:
        check_image(image, "image")
        return image.clone()
    kernel = disk_kernel(radius, alias, image.dtype, image.device)
    if _cpu_eligible(image):
        return _cpu.defocus_blur(image, kernel, radius, gaussian_kernel1d(alias), border_type)
    check_image(image, "image")
    return fft_filter2d(image, kernel, border_type).clamp(0.0, 1.0)


class GaussianBlur(nn.Module):
    """Module form of :func:`gaussian_blur`."""

    def __init__(self, radius_px: float, border_type: str = "replicate") -> None:
        super().__init__()
        self.radius_px = check_range(radius_px, "radius_px", 0.0)
        check_border_type(border_type)
        self.border_type = border_type

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return gaussian_blur(image, self.radius_px, self.border_type)


class MotionBlur(nn.Module):
    """Module form of :func:`motion_blur`."""

    def __init__(self, length_px: int, angle_deg: float = 0.0, border_type: str = "replicate") -> None:
        super().__init__()
        self.length_px = int(check_range(length_px, "length_px", 1.0))
        self.angle_deg = float(angle_deg)
        check_border_type(border_type)
        self.border_type = border_type

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return motion_blur(image, self.length_px, self.angle_deg, self.border_type)


class DefocusBlur(nn.Module):
    """Module form of :func:`defocus_blur`."""

    def __init__(self, radius_px: float, alias_sigma_px: float = 0.5, border_type: str = "replicate") -> None:
        super().__init__()
        self.radius_px = check_range(radius_px, "radius_px", 0.0)
        self.alias_sigma_px = check_range(alias_sigma_px, "alias_sigma_px", 0.0)
        check_border_type(border_type)
        self.border_type = border_type

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return defocus_blur(image, self.radius_px, self.alias_sigma_px, self.border_type)
