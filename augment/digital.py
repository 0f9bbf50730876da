"""Digital corruptions: JPEG compression (libjpeg, or kornia's differentiable codec) and pixelation (ImageNet-C)."""

from __future__ import annotations

import functools

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from kornia.enhance import jpeg_codec_differentiable
from torch import nn

from fcndepth.augment.filtering import apply_last_axis, apply_rows, banded_tiles
from fcndepth.augment.fused import NUMPY_FLOATS, is_channels_last, use_fused
from fcndepth.augment.params import check_range, per_sample
from fcndepth.checks import check_image, check_shape
from fcndepth.device import thread_map


def jpeg(image: torch.Tensor, quality: float | torch.Tensor) -> torch.Tensor:
    """Return ``image`` JPEG-encoded and decoded at ``quality`` (4:2:0 chroma, the standard tables).

    Two paths with one meaning: where a gradient is recorded through ``image``, off the CPU, or where some quality
    is not a whole number, kornia's differentiable codec (it models libjpeg with differentiable rounding and
    approximates it rather than reproducing it bit for bit; fractional qualities scale its tables). Otherwise the
    real codec, as a JPEG file would get it: each image rounded to 8 bits, saved at its quality with Pillow's
    defaults, decoded and divided by 255 (:func:`jpeg_libjpeg`, libjpeg through OpenCV, tested equal to Pillow's
    round trip). Both paths meet the stated tolerance against Pillow (docs/augment.md); the second *is* Pillow's
    round trip. The quality is the same number on both paths, and no randomness is involved on either.

    Args:
        image: (B, 3, H, W) float image in [0, 1]; any H, W (the codec pads to multiples of 16).
        quality: JPEG quality in [1, 100], float or (B,).
    """
    fast = use_fused(image, quality) and image.dtype == torch.float32
    if fast:  # jpeg_libjpeg checks the range image by image
        check_shape(image, ["B", 3, "H", "W"], "image")
    else:
        check_image(image, "image")
    b = image.shape[0]
    q = per_sample(quality, b, image, "quality", 1.0, 100.0).view(b)
    if fast and bool((q == q.round()).all()):
        return jpeg_libjpeg(image, [int(v) for v in q.tolist()])
    if fast:
        check_image(image, "image")
    return jpeg_codec_differentiable(image, q).clamp(0.0, 1.0)


def jpeg_libjpeg(image: torch.Tensor, quality: list[int]) -> torch.Tensor:
    """Return each image of ``image`` after a real JPEG round trip at ``quality[i]`` (not differentiable).

    The round trip of a JPEG file written by Pillow: the image rounded to 8 bits (``round(255 x)``, half to even),
    encoded with libjpeg's defaults at that quality (4:2:0 chroma, scaled standard tables, islow DCT), decoded,
    divided by 255. It runs through OpenCV's libjpeg, which gives Pillow's bytes back exactly (tested on KITTI
    frames at qualities 1-100) and releases the GIL, so the images are coded in a thread pool, conversions included.

    Args:
        image: (B, 3, H, W) float32 CPU image in [0, 1].
        quality: one whole quality in [1, 100] per image.

    Raises:
        ShapeError: on values outside [0, 1], as ``check_image`` (checked image by image in the pool).
    """
    x = image.detach()
    channels_last = is_channels_last(x)
    out = torch.empty_like(x, memory_format=torch.channels_last if channels_last else torch.contiguous_format)
    # (B, H, W, 3) views of a channels-last batch, else (B, 3, H, W) planes; no copy of the input either way.
    src = (x.permute(0, 2, 3, 1) if channels_last else x.contiguous()).numpy()
    dst = (out.permute(0, 2, 3, 1) if channels_last else out).numpy()

    in_range = [True] * image.shape[0]

    def code(i: int) -> None:
        # The range check, while the image is in cache for its conversion (NaN fails it).
        in_range[i] = bool(src[i].min() >= 0.0 and src[i].max() <= 1.0)
        # OpenCV codes BGR; convertScaleAbs rounds half to even and saturates.
        if channels_last:
            bgr = cv2.cvtColor(cv2.convertScaleAbs(src[i], alpha=255.0), cv2.COLOR_RGB2BGR)
        else:
            bgr = cv2.merge([cv2.convertScaleAbs(src[i, c], alpha=255.0) for c in (2, 1, 0)])
        ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality[i]])
        if not ok:
            raise RuntimeError(f"OpenCV could not JPEG-encode image {i} at quality {quality[i]}")
        # uint8 / 255 in float32, exactly as torch's division (checked on all 256 values).
        rgb = cv2.imdecode(data, cv2.IMREAD_COLOR_RGB)
        if channels_last:
            cv2.divide(rgb, _DIVISOR_255, dst=dst[i], dtype=cv2.CV_32F)
        else:
            for c, plane in enumerate(cv2.split(rgb)):
                cv2.divide(plane, _DIVISOR_255, dst=dst[i, c], dtype=cv2.CV_32F)

    thread_map(code, image.shape[0])
    if not all(in_range):
        check_image(image, "image")  # raises with the range of the whole batch
    return out


# A scalar for every channel (a bare float would be OpenCV's Scalar(255, 0, 0, 0)).
_DIVISOR_255 = (255.0, 255.0, 255.0, 255.0)


def box_shrink_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Return the (n_out, n_in) matrix of a box-filter shrink: each output averages the inputs whose centres fall
    in its footprint ``((i + 0.5) s - s/2, (i + 0.5) s + s/2]``, ``s = n_in / n_out`` (Pillow's ``BOX`` weights)."""
    s = n_in / n_out
    centre = (torch.arange(n_out, dtype=torch.float64) + 0.5) * s
    offset = (torch.arange(n_in, dtype=torch.float64) + 0.5)[None, :] - centre[:, None]
    weights = ((offset > -s / 2) & (offset <= s / 2)).to(torch.float64)
    return (weights / weights.sum(1, keepdim=True)).to(dtype=dtype, device=device)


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
    if use_fused(image) and image.dtype in NUMPY_FLOATS:
        return _pixelate_segments(image, small)
    rows = banded_tiles(box_shrink_matrix(h, small[0], image.dtype, image.device).t(), 64)
    cols = banded_tiles(box_shrink_matrix(w, small[1], image.dtype, image.device).t(), 64)
    down = apply_last_axis(apply_rows(image, rows), cols)
    return F.interpolate(down, size=(h, w), mode="nearest-exact")


def _pixelate_segments(image: torch.Tensor, small: tuple[int, int]) -> torch.Tensor:
    # The footprints of box_shrink_matrix are contiguous runs of rows (columns): sum each run into its output row
    # (column) with index_add_, divide by the run lengths (within 1e-7 of the matrix products), then copy the
    # block means out along the runs of torch's nearest-exact index. A channels-last batch is taken as
    # (B, H, W * 3) rows of interleaved values, each column index repeated for its 3 channels.
    x = image.detach()
    b, c, h, w = x.shape
    channels_last = is_channels_last(x)
    rows = x.permute(0, 2, 3, 1).reshape(b, h, w * c) if channels_last else x.contiguous()
    axis_h, axis_w = (1, 2) if channels_last else (2, 3)
    per_value = c if channels_last else 1
    (run_of_row, row_count, row_copies), (run_of_col, col_count, col_copies) = (
        _box_runs(h, small[0]), _box_runs(w, small[1], per_value))
    shape = list(rows.shape)
    shape[axis_h] = small[0]
    sums = torch.zeros(shape, dtype=x.dtype).index_add_(axis_h, run_of_row, rows)
    shape[axis_w] = small[1] * per_value
    sums = torch.zeros(shape, dtype=x.dtype).index_add_(axis_w, run_of_col, sums)
    counts = row_count.view(-1, 1).to(x.dtype) * col_count.view(1, -1).to(x.dtype)
    means = sums.div_(counts).numpy()
    if channels_last:  # whole pixels (3 values) are copied
        means = means.reshape(b, small[0], small[1], c)
    means = np.repeat(np.repeat(means, col_copies, axis=axis_w), row_copies, axis=axis_h)
    out = torch.from_numpy(means)
    return out.permute(0, 3, 1, 2) if channels_last else out


@functools.lru_cache(maxsize=64)
def _box_runs(n_in: int, n_out: int, per_value: int = 1) -> tuple[torch.Tensor, torch.Tensor, np.ndarray]:
    """Return (the output run of each input value (n_in * per_value,), inputs per output value
    (n_out * per_value,), nearest-exact copies of each output position (n_out,)) for ``per_value`` interleaved
    values per position."""
    inside = box_shrink_matrix(n_in, n_out, torch.float64, torch.device("cpu")) > 0
    source = F.interpolate(torch.arange(n_out, dtype=torch.float32).view(1, 1, -1), size=n_in, mode="nearest-exact")
    copies = np.bincount(source.long().flatten().numpy(), minlength=n_out)
    run = inside.to(torch.uint8).argmax(0)
    channel = torch.arange(per_value)
    return (run.view(-1, 1) * per_value + channel).flatten(), inside.sum(1).repeat_interleave(per_value), copies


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
