"""Digital corruptions: JPEG compression (libjpeg, or kornia's differentiable codec) and pixelation (ImageNet-C)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from kornia.enhance import jpeg_codec_differentiable
from torch import nn

from fcndepth.augment._cpu import digital as _cpu
from fcndepth.augment.filtering import apply_last_axis, apply_rows, banded_tiles, box_shrink_matrix
from fcndepth.augment.params import check_layout, check_range, per_sample
from fcndepth.checks import check_image


def jpeg(image: torch.Tensor, quality: float | torch.Tensor) -> torch.Tensor:
    """Return ``image`` JPEG-encoded and decoded at ``quality`` (4:2:0 chroma, the standard tables).

    Two paths with one meaning: where a gradient is recorded through ``image``, off the CPU, or where some quality
    is not a whole number, kornia's differentiable codec (it models libjpeg with differentiable rounding and
    approximates it rather than reproducing it bit for bit; fractional qualities scale its tables). Otherwise the
    real codec, as a JPEG file would get it: each image rounded to 8 bits, saved at its quality with Pillow's
    defaults, decoded and divided by 255 (libjpeg through OpenCV, :mod:`fcndepth.augment._cpu.digital`, tested
    equal to Pillow's round trip). Both paths meet the stated tolerance against Pillow (docs/augment.md); the
    second *is* Pillow's round trip. The quality is the same number on both paths, and no randomness is involved
    on either.

    Args:
        image: (B, 3, H, W) float image in [0, 1]; any H, W (the codec pads to multiples of 16).
        quality: JPEG quality in [1, 100], float or (B,).

    Raises:
        ShapeError: on a non-float, out-of-range or wrongly shaped image.
        ConfigError: on a quality outside [1, 100].
    """
    check_layout(image, "image")
    b = image.shape[0]
    q = per_sample(quality, b, image, "quality", 1.0, 100.0).view(b)
    if _cpu.jpeg_eligible(image, quality, q):
        return _cpu.jpeg(image, [int(v) for v in q.tolist()])
    check_image(image, "image")
    return jpeg_codec_differentiable(image, q).clamp(0.0, 1.0)


def pixelate(image: torch.Tensor, factor: float) -> torch.Tensor:
    """Return ``image`` shrunk by ``factor`` with a box filter and enlarged back by nearest (ImageNet-C).

    ImageNet-C resizes with Pillow's ``BOX`` filter both ways: shrinking averages the input pixels whose centres
    fall in each output pixel's footprint (applied here as two matrix products), enlarging copies the pixel whose
    footprint holds the output pixel's centre (torch's ``nearest-exact``).

    Args:
        image: (B, 3, H, W) float image in [0, 1].
        factor: size ratio in (0, 1]; 1 = identity.
    """
    check_image(image, "image")
    f = check_range(factor, "factor", 0.0, 1.0, low_open=True)
    h, w = image.shape[-2:]
    small = (max(1, int(h * f)), max(1, int(w * f)))
    if small == (h, w):
        return image.clone()
    if _cpu.pixelate_eligible(image):
        return _cpu.pixelate(image, small)
    rows = banded_tiles(box_shrink_matrix(h, small[0], image.dtype, image.device).t(), 64)
    cols = banded_tiles(box_shrink_matrix(w, small[1], image.dtype, image.device).t(), 64)
    down = apply_last_axis(apply_rows(image, rows), cols)
    return F.interpolate(down, size=(h, w), mode="nearest-exact")


class Jpeg(nn.Module):
    """Module form of :func:`jpeg`."""

    def __init__(self, quality: float) -> None:
        super().__init__()
        self.quality = check_range(quality, "quality", 1.0, 100.0)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return jpeg(image, self.quality)


class Pixelate(nn.Module):
    """Module form of :func:`pixelate`."""

    def __init__(self, factor: float) -> None:
        super().__init__()
        self.factor = check_range(factor, "factor", 0.0, 1.0, low_open=True)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return pixelate(image, self.factor)
