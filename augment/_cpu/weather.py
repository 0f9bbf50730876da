"""Haze, fog, rain and snow for CPU batches without a gradient: in place (:mod:`.fused`), or through OpenCV.

Haze and fog write one fresh buffer image by image, each image's range check just before its steps (for fog it
also gives the image's peak). Rain writes kornia's streak pixels for the same draws straight into one checked copy
of the image. Snow runs kornia's lightness map through OpenCV's HLS conversions, image by image in the shared
thread pool. The predicate is :func:`.fused.eligible`, and for snow :func:`snow_eligible` (float32 only).
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from fcndepth.augment._cpu import fused
from fcndepth.augment._cpu.fused import is_channels_last, map_checked
from fcndepth.checks import check_image
from fcndepth.speed.threads import thread_map


def transmission(depth: torch.Tensor, beta: torch.Tensor, valid: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Return ``exp(-beta * depth)``, 0 where ``valid`` is False: the plain path's product and exponential (bit for
    bit), in place in one buffer.

    Args:
        depth: (B, 1, H, W) checked depth in metres.
        beta: (B, 1, 1, 1) extinction coefficients in 1/m.
        valid: (B, 1, H, W) mask of valid depth.
        dtype: the image's dtype, which the transmission takes.
    """
    t = torch.mul(depth.detach().to(dtype), -beta).exp_()
    return t.masked_fill_(~valid, 0.0)


def blend_haze(image: torch.Tensor, t: torch.Tensor, airlight: torch.Tensor) -> torch.Tensor:
    """Return ``image * t + airlight * (1 - t)`` (bit for bit as the plain path) for (B, 1, H, W) ``t``.

    Written channels-first, which is faster than broadcasting ``t`` over the 3 interleaved channels of a
    channels-last batch.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    scattered = torch.rsub(t, 1.0).mul_(airlight)

    def step(x: torch.Tensor, out: torch.Tensor, i: int, peak: torch.Tensor) -> None:
        torch.mul(x, t[i], out=out).add_(scattered[i])

    return map_checked(image, step, layout="channels_first")


def fog(image: torch.Tensor, field: torch.Tensor, strength: torch.Tensor) -> torch.Tensor:
    """Return ImageNet-C's fog as ``clip(x * scale + field * (strength * scale))`` (within 3 ulp of the plain path).

    ``scale = max(x) / (max(x) + strength)`` per image, its peak from the image's range check.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    density = field.detach()

    def step(x: torch.Tensor, out: torch.Tensor, i: int, peak: torch.Tensor) -> None:
        scale = peak / (peak + strength[i]).clamp_min(1e-12)
        torch.addcmul(density[i] * (strength[i] * scale), x, scale, out=out).clamp_(0.0, 1.0)

    return map_checked(image, step, layout="channels_first")


def rain(image: torch.Tensor, coordinates: torch.Tensor, drop_height_px: int, drop_width_px: int) -> torch.Tensor:
    """Return kornia's ``RandomRain`` output (bit for bit, tested) for one streak shape shared by the batch.

    kornia rasterises every streak into a per-pixel hit count, then selects ``200 / 255`` where it is positive:
    three image-sized passes and a count buffer. Here the same pixels, from the same start coordinates, line
    steps and rounding, are written into one copy of the image (made image by image with the range check).

    Raises:
        ShapeError: for values outside [0, 1], checked image by image while copying.
    """
    b, _, h, w = image.shape
    size = max(drop_height_px, abs(drop_width_px))
    last_dy = drop_height_px - 1
    last_dx = drop_width_px - 1 if drop_width_px > 0 else (drop_width_px + 1 if drop_width_px < 0 else 0)
    dy = torch.linspace(0, last_dy, steps=size, dtype=torch.long)
    dx = torch.linspace(0, last_dx, steps=size, dtype=torch.long)
    # Start positions as kornia computes them: float32 draw times the admissible range, truncated, kept inside.
    rows_c = torch.tensor(h - last_dy, dtype=torch.long)
    cols_c = torch.tensor(w - abs(last_dx), dtype=torch.long)
    start_rows = torch.minimum((coordinates[..., 0] * rows_c).long(), rows_c - 1)
    start_cols = torch.minimum((coordinates[..., 1] * cols_c).long(), cols_c - 1) + max(-last_dx, 0)
    channels_last = is_channels_last(image)
    if not channels_last:
        image = image.contiguous()
    # One copy, each image checked while it is in cache.
    out = map_checked(image, lambda x, copy, i, peak: copy.copy_(x))
    pixel = ((start_rows.unsqueeze(2) + dy) * w + start_cols.unsqueeze(2) + dx).reshape(b, -1)  # (B, drops * steps)
    if channels_last:  # one row of 3 channel values per pixel
        rows = (pixel + (torch.arange(b) * (h * w)).view(b, 1)).flatten()
        out.permute(0, 2, 3, 1).view(b * h * w, 3).index_fill_(0, rows, 200 / 255)
    else:
        for i in range(b):
            out[i].view(3, h * w).index_fill_(1, pixel[i], 200 / 255)
    return out


def snow_eligible(image: torch.Tensor, snow_coefficient: object, brightness: object) -> bool:
    """Return whether OpenCV's HLS conversions compute the snow: a float32 :func:`.fused.eligible` batch."""
    return fused.eligible(image, snow_coefficient, brightness) and image.dtype == torch.float32


def snow(image: torch.Tensor, coefficient: torch.Tensor, brightness: torch.Tensor) -> torch.Tensor:
    """Return kornia's snow (within 2e-6) through OpenCV's HLS conversions, channels-last, for (B,) parameters.

    The same lightness ``(max + min) / 2``, threshold and scaling ``min(b L, 1)`` at fixed hue and saturation,
    one image at a time (its working set stays in cache, and OpenCV releases the GIL for the pool); the result is
    channels-last, the layout OpenCV writes.

    Raises:
        ShapeError: for values outside [0, 1], checked image by image in the same pass.
    """
    coefficients, factors = coefficient.tolist(), brightness.tolist()
    b, _, h, w = image.shape
    x = image.detach()
    hwc = x.permute(0, 2, 3, 1)
    src = hwc.numpy() if hwc.is_contiguous() else None
    planes = None if src is not None else x.contiguous().numpy()
    out = torch.empty((b, h, w, 3), dtype=torch.float32)
    dst = out.numpy()

    in_range = [True] * b

    def one(i: int) -> None:
        rgb = src[i] if src is not None else cv2.merge([planes[i, c] for c in range(3)])
        in_range[i] = bool(rgb.min() >= 0.0 and rgb.max() <= 1.0)  # NaN fails
        hls = cv2.cvtColor(rgb, cv2.COLOR_RGB2HLS)
        light = hls[..., 1]
        scaled = np.minimum(np.multiply(light, np.float32(factors[i])), np.float32(1.0))
        np.copyto(light, scaled, where=light < np.float32(coefficients[i]))
        np.clip(cv2.cvtColor(hls, cv2.COLOR_HLS2RGB, dst=dst[i]), 0.0, 1.0, out=dst[i])

    thread_map(one, b)
    if not all(in_range):
        check_image(image, "image")  # raises with the range of the whole batch
    return out.permute(0, 3, 1, 2)
