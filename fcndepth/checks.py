"""Input checks shared by every public function (after kornia's ``KORNIA_CHECK_SHAPE``)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from fcndepth.errors import ShapeError


def check_shape(x: torch.Tensor, dims: Sequence[str | int], name: str = "input") -> None:
    """Raise ShapeError unless ``x`` is a tensor whose shape matches ``dims``.

    Args:
        x: tensor to check.
        dims: one entry per axis: an int fixes that axis, a string (``"B"``, ``"H"``) accepts any size.
        name: what the tensor is called in the error message.

    Raises:
        ShapeError: if ``x`` is not a tensor, has another rank, or a fixed axis differs.
    """
    if not isinstance(x, torch.Tensor):
        raise ShapeError(f"{name}: expected a torch.Tensor of shape {tuple(dims)}, got {type(x).__name__}")
    expected = "(" + ", ".join(str(d) for d in dims) + ")"
    if x.dim() != len(dims):
        raise ShapeError(f"{name}: expected shape {expected}, got {tuple(x.shape)}")
    for size, dim in zip(x.shape, dims):
        if isinstance(dim, int) and size != dim:
            raise ShapeError(f"{name}: expected shape {expected}, got {tuple(x.shape)}")


def check_image(x: torch.Tensor, name: str = "image", channels: int | None = 3) -> None:
    """Raise ShapeError unless ``x`` is a float (B, C, H, W) image batch with values in [0, 1].

    Args:
        x: the batch.
        name: what the tensor is called in the error message.
        channels: the required channel count, or None for any.

    Raises:
        ShapeError: on another rank, channel count, a non-float dtype, or values outside [0, 1].
    """
    check_shape(x, ["B", channels if channels is not None else "C", "H", "W"], name)
    if not x.is_floating_point():
        raise ShapeError(f"{name}: expected a float image in [0, 1], got dtype {x.dtype}")
    if x.numel():
        lo, hi = (float(v) for v in torch.aminmax(memory_order_view(x.detach())))
        if not (lo >= 0.0 and hi <= 1.0):
            raise ShapeError(f"{name}: expected values in [0, 1], got range [{lo:.4g}, {hi:.4g}]")


def memory_order_view(x: torch.Tensor) -> torch.Tensor:
    """Return ``x`` permuted so that its axes run in memory order (outermost first): a contiguous view of a dense
    tensor in any layout, e.g. (B, H, W, C) for a channels-last batch.

    Order-free reductions (min, max, sums) over the view visit memory sequentially; over a channels-last batch
    taken as (B, C, H, W) torch's ``aminmax`` is about 6 times as slow.
    """
    order = sorted(range(x.dim()), key=lambda d: (-x.stride(d), d))
    return x.permute(order)


def check_same_hw(a: torch.Tensor, b: torch.Tensor, name_a: str, name_b: str) -> None:
    """Raise ShapeError unless the last two axes (H, W) and the batch size of ``a`` and ``b`` agree."""
    if a.shape[0] != b.shape[0] or a.shape[-2:] != b.shape[-2:]:
        raise ShapeError(
            f"{name_a} and {name_b} must share batch size and (H, W): got {tuple(a.shape)} and {tuple(b.shape)}"
        )
