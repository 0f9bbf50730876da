"""The in-place engine of the pointwise, noise and weather corruptions on a CPU batch without a gradient.

Written as a chain of torch expressions, a pointwise op allocates a fresh image-sized temporary per step (page
faults on first touch). This engine allocates the output once and runs every later step in place on it, in the
batch's own memory layout, image by image (:func:`map_checked`, the images spread over the shared thread pool
:func:`fcndepth.speed.threads.thread_map`): each image's [0, 1] check runs just before its steps, so the op
reads the image from cache. Whole images rather than smaller, cache-sized chunks: every torch call pays a fixed
thread wake-up, which a chunk loop pays many times over (docs/performance.md). The ops keep their plain torch
(or kornia) expression for autograd and other devices; :func:`eligible` picks the path.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from fcndepth.checks import check_image, memory_order_view
from fcndepth.speed.threads import thread_map

#: Float dtypes that numpy can view (the per-image range check then runs in numpy, in the thread pool).
NUMPY_FLOATS = (torch.float16, torch.float32, torch.float64)

#: Exponents for which ``torch.pow`` takes an exact fast path (a product or a square root).
EXACT_POWERS = (0.5, 1.0, 2.0, 3.0)


def eligible(image: object, *params: object) -> bool:
    """Return whether the fast path applies: a non-empty CPU tensor and no gradient to record through any input."""
    if not isinstance(image, torch.Tensor) or image.device.type != "cpu" or not image.numel():
        return False
    if not torch.is_grad_enabled():
        return True
    return not any(isinstance(p, torch.Tensor) and p.requires_grad for p in (image, *params))


def is_channels_last(x: torch.Tensor) -> bool:
    """Return whether ``x`` is laid out (B, H, W, C) in memory and not also contiguous as (B, C, H, W).

    ``torch.from_numpy(hwc_frames).permute(0, 3, 1, 2)`` gives that layout, and elementwise ops keep it.
    """
    return x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()


#: ``step(x, out, i, peak)``: write the op of image ``x`` (3, H, W) into ``out`` (3, H, W); ``peak`` is its maximum.
ImageStep = Callable[[torch.Tensor, torch.Tensor, int, torch.Tensor], None]


def map_checked(image: torch.Tensor, step: ImageStep, name: str = "image", layout: str = "keep") -> torch.Tensor:
    """Return a fresh batch written by ``step`` image by image, each image's range checked just before its step.

    One image stays in cache between the check and the op's first read of it, where checking the whole batch
    first reads it from memory twice. For float16/32/64 the images run in the shared thread pool
    (:func:`fcndepth.speed.threads.thread_map`), so ``step`` must only touch image ``i`` of ``out``.

    Args:
        image: (B, 3, H, W) float image batch (shape and dtype checked by the op).
        step: the op on one image (``ImageStep``).
        name: what the batch is called in error messages.
        layout: ``"keep"`` (the input's memory layout where it is dense) or ``"channels_first"``.

    Raises:
        ShapeError: for values outside [0, 1] (NaN included), with :func:`fcndepth.checks.check_image`'s
            message for the whole batch (after the steps).
    """
    x = image.detach()
    out = torch.empty_like(x) if layout == "keep" else torch.empty_like(x, memory_format=torch.contiguous_format)
    b = x.shape[0]
    in_range = [True] * b
    if x.dtype in NUMPY_FLOATS:
        # Images in the shared pool: numpy's min and max over each image's memory-order view, then its step
        # (torch releases the GIL).
        views = [memory_order_view(x[i]).numpy() for i in range(b)]

        def one(i: int) -> None:
            lo, hi = views[i].min(), views[i].max()
            in_range[i] = bool(lo >= 0.0 and hi <= 1.0)  # NaN fails
            step(x[i], out[i], i, torch.tensor(hi, dtype=x.dtype))

        thread_map(one, b)
    else:
        for i in range(b):
            lo, hi = torch.aminmax(memory_order_view(x[i]))
            in_range[i] = lo.item() >= 0.0 and hi.item() <= 1.0
            step(x[i], out[i], i, hi)
    if not all(in_range):
        check_image(image, name)  # raises with the range of the whole batch
    return out


def power_into(x: torch.Tensor, exponent: float | torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """Write ``x ** exponent`` (``x >= 0``, exponent a float or broadcastable tensor > 0) into ``out``; return it.

    Computed as ``exp(exponent * log(x))``, because ``torch.pow`` with a non-integer exponent runs unvectorised
    on the CPU. That is within 2e-7 of the float64 power on [0, 1] (``x = 0`` gives ``exp(-inf) = 0``); a float
    exponent in ``EXACT_POWERS`` keeps torch's exact product or square root.
    """
    if isinstance(exponent, float) and exponent in EXACT_POWERS:
        return torch.pow(x, exponent, out=out)
    torch.log(x, out=out)
    return out.mul_(exponent).exp_()

