"""Weather: haze from depth (atmospheric scattering), fog from a plasma fractal, rain and snow (kornia).

Haze follows Koschmieder's model ``I = J * t + A * (1 - t)``, ``t = exp(-beta * d)``: visibility (contrast
threshold 5 %) is ``3.0 / beta`` and meteorological range (2 %) ``3.912 / beta``. Fog without depth follows
ImageNet-C: ``clip((x + s * plasma) * max(x) / (max(x) + s))``.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from kornia.augmentation import RandomRain, RandomSnow
from kornia.contrib import diamond_square
from torch import nn

from fcndepth.augment._cpu import small_convolutions
from fcndepth.augment._cpu import weather as _cpu
from fcndepth.augment._cpu.fused import eligible as _cpu_eligible
from fcndepth.augment.params import check_layout, check_range, per_sample
from fcndepth.checks import check_image, check_shape
from fcndepth.errors import ShapeError

# The fog field is grown at 1/FIELD_REDUCTION of the image size (see plasma_field).
FIELD_REDUCTION = 4


def check_dense_depth(depth: torch.Tensor, image: torch.Tensor, min_valid_fraction: float) -> torch.Tensor:
    """Return the (B, 1, H, W) bool mask of valid depth (finite, > 0) after checking the map is dense enough.

    Raises:
        ShapeError: if ``depth`` is not a float (B, 1, H, W) map matching ``image`` or some image has fewer than
            ``min_valid_fraction`` valid pixels (sparse LiDAR depth cannot drive haze).
    """
    check_shape(depth, [image.shape[0], 1, image.shape[-2], image.shape[-1]], "depth")
    if not depth.is_floating_point():
        raise ShapeError(f"depth: expected float metres, got dtype {depth.dtype}")
    valid = (depth > 0) & (depth < math.inf)  # finite and > 0 (NaN fails both), in 3 passes against isfinite's 5
    frac = valid.flatten(1).sum(1) / (depth.shape[-2] * depth.shape[-1])
    if depth.shape[0] and float(frac.min()) < min_valid_fraction:
        worst = int(frac.argmin())
        raise ShapeError(
            f"depth: haze needs a dense depth map (at least {min_valid_fraction:.0%} valid pixels per image), "
            f"got {float(frac[worst]):.1%} valid in image {worst} (sparse LiDAR depth is not enough)"
        )
    return valid


def haze(
    image: torch.Tensor,
    depth: torch.Tensor,
    beta_per_m: float | torch.Tensor,
    airlight: float | torch.Tensor = 0.8,
    min_valid_fraction: float = 0.95,
) -> torch.Tensor:
    """Return ``image * t + airlight * (1 - t)`` with transmission ``t = exp(-beta_per_m * depth)``.

    Pixels without valid depth (0, negative or non-finite, e.g. sky) are taken as infinitely far: ``t = 0``.

    Args:
        image: (B, 3, H, W) float image in [0, 1] (the haze-free radiance J).
        depth: (B, 1, H, W) dense depth in metres.
        beta_per_m: extinction coefficient in 1/m, float or (B,).
        airlight: atmospheric light A in [0, 1], float or (B,).
        min_valid_fraction: the least fraction of valid depth pixels per image.

    Returns:
        (B, 3, H, W) hazy image, differentiable in ``image``, ``depth`` and tensor parameters.

    Raises:
        ShapeError: on a bad image, a missing, mis-shaped or sparse depth map.
    """
    check_layout(image, "image")
    return _blend_haze(image, transmission(depth, beta_per_m, image, min_valid_fraction), airlight)


def transmission(
    depth: torch.Tensor, beta_per_m: float | torch.Tensor, image: torch.Tensor, min_valid_fraction: float = 0.95
) -> torch.Tensor:
    """Return the (B, 1, H, W) transmission ``exp(-beta_per_m * depth)``, 0 where depth is not valid (sky).

    Args:
        depth: (B, 1, H, W) dense depth in metres.
        beta_per_m: extinction coefficient in 1/m, float or (B,).
        image: the image batch it is for (its shape, dtype and device).
        min_valid_fraction: the least fraction of valid depth pixels per image.

    Raises:
        ShapeError: on a missing, mis-shaped or sparse depth map.
    """
    if depth is None:
        raise ShapeError("depth: haze needs a dense depth map (B, 1, H, W) in metres, got None")
    valid = check_dense_depth(depth, image, min_valid_fraction)
    beta = per_sample(beta_per_m, image.shape[0], image, "beta_per_m", 0.0)
    if _cpu_eligible(depth, beta_per_m):
        return _cpu.transmission(depth, beta, valid, image.dtype)
    d = torch.where(valid, depth, torch.ones_like(depth)).to(image.dtype)
    return torch.where(valid, torch.exp(-beta * d), torch.zeros_like(d))


def apply_haze(image: torch.Tensor, transmission_map: torch.Tensor, airlight: float | torch.Tensor) -> torch.Tensor:
    """Return ``image * t + airlight * (1 - t)`` for a (B, 1, H, W) transmission ``t`` (:func:`transmission`).

    Raises:
        ShapeError: on a bad image or a transmission map of another size.
    """
    check_layout(image, "image")
    check_shape(transmission_map, [image.shape[0], 1, image.shape[-2], image.shape[-1]], "transmission_map")
    return _blend_haze(image, transmission_map, airlight)


def _blend_haze(image: torch.Tensor, t: torch.Tensor, airlight: float | torch.Tensor) -> torch.Tensor:
    # The image's range is checked here (on the CPU engine together with the blend).
    a = per_sample(airlight, image.shape[0], image, "airlight", 0.0, 1.0)
    if _cpu_eligible(image, t, airlight):
        return _cpu.blend_haze(image, t, a)
    check_image(image, "image")
    return image * t + a * (1.0 - t)


def plasma_field(
    batch: int, height: int, width: int, roughness: float, like: torch.Tensor, generator: torch.Generator | None
) -> torch.Tensor:
    """Return (B, 1, H, W) plasma fractals in [0, 1] (kornia's ``diamond_square``, draws from ``generator``).

    The fractal is grown at a quarter of the size and enlarged bilinearly: its finest octaves carry
    ``roughness ** k`` of the weight, and growing it at full size is far slower (docs/performance.md).
    """
    dev = generator.device if generator is not None else like.device
    draw = functools.partial(torch.rand, generator=generator)
    small = (max(2, -(-height // FIELD_REDUCTION)), max(2, -(-width // FIELD_REDUCTION)))
    with small_convolutions(dev):
        field = diamond_square(
            (batch, 1, *small), roughness=roughness, random_fn=draw, normalize_range=(0.0, 1.0), device=dev,
            dtype=like.dtype,
        ).to(like.device)
    if small != (height, width):
        field = F.interpolate(field, size=(height, width), mode="bilinear", align_corners=False)
    return field.clamp(0.0, 1.0)


def fog(image: torch.Tensor, field: torch.Tensor, strength: float | torch.Tensor) -> torch.Tensor:
    """Return ImageNet-C's fog ``clip((x + strength * field) * max(x) / (max(x) + strength))``.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        field: (B, 1, H, W) fog density in [0, 1], e.g. :func:`plasma_field`.
        strength: fog strength >= 0 (ImageNet-C's first parameter), float or (B,).

    Raises:
        ShapeError: on a bad image or a field of another size.
        ConfigError: on a negative strength.
    """
    check_layout(image, "image")
    check_shape(field, [image.shape[0], 1, image.shape[-2], image.shape[-1]], "field")
    s = per_sample(strength, image.shape[0], image, "strength", 0.0)
    if _cpu_eligible(image, field, strength):
        return _cpu.fog(image, field, s)
    check_image(image, "image")
    peak = image.amax(dim=(1, 2, 3), keepdim=True)
    return ((image + s * field) * peak / (peak + s).clamp_min(1e-12)).clamp(0.0, 1.0)


def rain(
    image: torch.Tensor,
    number_of_drops: int,
    drop_height_px: int,
    drop_width_px: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Return ``image`` with rain streaks drawn by kornia's ``RandomRain`` at positions from ``generator``.

    Where no gradient is recorded on the CPU, kornia's streak pixels for the same draws are written straight into
    a copy of the image (:func:`fcndepth.augment._cpu.weather.rain`; equal to kornia's output, tested).

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        number_of_drops: streaks per image.
        drop_height_px: streak length down the rows, 1 <= h < H.
        drop_width_px: streak slant across the columns, |w| < W (negative slants the other way).
        generator: source of the streak positions (independent per image).

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a negative drop count or a streak that does not fit the image.
    """
    check_layout(image, "image")
    b, _, h, w = image.shape
    n = int(check_range(number_of_drops, "number_of_drops", 0.0))
    dh = int(check_range(drop_height_px, "drop_height_px", 1.0, h - 1))
    dw = int(check_range(drop_width_px, "drop_width_px", -(w - 1), w - 1))
    dev = generator.device if generator is not None else image.device
    coordinates = torch.rand(b, n, 2, generator=generator, device=dev).to(image.device)
    if _cpu_eligible(image):
        return _cpu.rain(image, coordinates, dh, dw)
    check_image(image, "image")
    params = {
        "number_of_drops_factor": torch.full((b,), n, dtype=torch.long),
        "coordinates_factor": coordinates,
        "drop_height_factor": torch.full((b,), dh, dtype=torch.long),
        "drop_width_factor": torch.full((b,), dw, dtype=torch.long),
    }
    return RandomRain(p=1.0).apply_transform(image, params, {}).clamp(0.0, 1.0)


def snow(image: torch.Tensor, snow_coefficient: float | torch.Tensor, brightness: float | torch.Tensor) -> torch.Tensor:
    """Return kornia's snow: pixels of HLS lightness below ``snow_coefficient`` get it scaled by ``brightness``.

    Where a gradient is recorded or off the CPU this is kornia's ``RandomSnow`` itself. Otherwise the same map
    goes through OpenCV's HLS conversions image by image (:func:`fcndepth.augment._cpu.weather.snow`): the same
    lightness ``(max + min) / 2``, threshold and scaling ``min(b L, 1)`` at fixed hue and saturation, within 2e-6
    of kornia's output (tested); kornia's HLS round trip of the other pixels is likewise the identity to rounding.

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        snow_coefficient: lightness threshold in [0, 1], float or (B,).
        brightness: lightness factor >= 1, float or (B,).

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a threshold outside [0, 1] or a factor below 1.
    """
    check_layout(image, "image")
    b = image.shape[0]
    params = {
        "snow_coefficient": per_sample(snow_coefficient, b, image, "snow_coefficient", 0.0, 1.0).view(b),
        "brightness": per_sample(brightness, b, image, "brightness", 1.0).view(b),
    }
    if _cpu.snow_eligible(image, snow_coefficient, brightness):
        return _cpu.snow(image, params["snow_coefficient"], params["brightness"])
    check_image(image, "image")
    return RandomSnow(p=1.0).apply_transform(image, params, {})


class Haze(nn.Module):
    """Module form of :func:`haze`; ``forward(image, depth)``."""

    def __init__(self, beta_per_m: float, airlight: float = 0.8, min_valid_fraction: float = 0.95) -> None:
        super().__init__()
        self.beta_per_m = check_range(beta_per_m, "beta_per_m", 0.0)
        self.airlight = check_range(airlight, "airlight", 0.0, 1.0)
        self.min_valid_fraction = check_range(min_valid_fraction, "min_valid_fraction", 0.0, 1.0)

    def forward(self, image: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        return haze(image, depth, self.beta_per_m, self.airlight, self.min_valid_fraction)


class Fog(nn.Module):
    """Module form of :func:`fog`; ``forward(image, field)``."""

    def __init__(self, strength: float) -> None:
        super().__init__()
        self.strength = check_range(strength, "strength", 0.0)

    def forward(self, image: torch.Tensor, field: torch.Tensor) -> torch.Tensor:
        return fog(image, field, self.strength)


class Rain(nn.Module):
    """Module form of :func:`rain`; ``forward(image, generator=None)``."""

    def __init__(self, number_of_drops: int, drop_height_px: int, drop_width_px: int) -> None:
        super().__init__()
        self.number_of_drops = int(check_range(number_of_drops, "number_of_drops", 0.0))
        self.drop_height_px = int(check_range(drop_height_px, "drop_height_px", 1.0))
        self.drop_width_px = int(drop_width_px)

    def forward(self, image: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        return rain(image, self.number_of_drops, self.drop_height_px, self.drop_width_px, generator)


class Snow(nn.Module):
    """Module form of :func:`snow`."""

    def __init__(self, snow_coefficient: float, brightness: float) -> None:
        super().__init__()
        self.snow_coefficient = check_range(snow_coefficient, "snow_coefficient", 0.0, 1.0)
        self.brightness = check_range(brightness, "brightness", 1.0)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return snow(image, self.snow_coefficient, self.brightness)
