"""JPEG through libjpeg (OpenCV) and pixelation by box runs, for CPU batches without a gradient.

:func:`jpeg` is the real codec, as a JPEG file would get it: each image rounded to 8 bits, encoded and decoded by
OpenCV's libjpeg (Pillow's defaults, and Pillow's bytes back exactly), divided by 255, the images in the shared
thread pool. :func:`pixelate` sums the box footprints as runs of rows and columns instead of matrix products.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from fcndepth.augment._cpu import fused
from fcndepth.augment._cpu.fused import NUMPY_FLOATS, is_channels_last
from fcndepth.augment.filtering import box_shrink_matrix
from fcndepth.checks import check_image
from fcndepth.speed.threads import thread_map


def jpeg_eligible(image: torch.Tensor, quality: object, q: torch.Tensor) -> bool:
    """Return whether libjpeg codes ``image``: a float32 :func:`.fused.eligible` batch and every quality whole.

    Args:
        image: the checked (B, 3, H, W) batch.
        quality: the op's ``quality`` argument (a float, or a (B,) tensor that may record a gradient).
        q: the (B,) qualities it stands for, as the op coerced them.
    """
    return fused.eligible(image, quality) and image.dtype == torch.float32 and bool((q == q.round()).all())


def jpeg(image: torch.Tensor, quality: list[int]) -> torch.Tensor:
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


def pixelate_eligible(image: torch.Tensor) -> bool:
    """Return whether the box-run path pixelates ``image``: a :func:`.fused.eligible` batch of a numpy float."""
    return fused.eligible(image) and image.dtype in NUMPY_FLOATS


def pixelate(image: torch.Tensor, small: tuple[int, int]) -> torch.Tensor:
    """Return the checked ``image`` box-shrunk to ``small`` (H, W) and enlarged back by nearest-exact.

    The footprints of ``box_shrink_matrix`` are contiguous runs of rows (columns): each run is summed into its
    output row (column) with ``index_add_`` and divided by the run lengths (within 1e-7 of the matrix products),
    then the block means are copied out along the runs of torch's nearest-exact index. A channels-last batch is
    taken as (B, H, W * 3) rows of interleaved values, each column index repeated for its 3 channels, and keeps
    its layout.
    """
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
