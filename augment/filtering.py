"""Linear filtering engines for image batches: banded matrix products along each axis, and FFT convolution.

A separable filter is applied one axis at a time as products with banded matrices, one tile of outputs at a
time: a tile of ``c`` outputs is a window of about ``c + 2r`` inputs (a strided view of the image, no copy) times
a ``(c + 2r, c)`` matrix into which the border rule is folded, so nothing is padded and the products run near the
machine's matrix-multiply peak (a depthwise convolution on CPU runs far below it; docs/performance.md). With
outputs at every pixel this is the exact discrete correlation up to float rounding; the matrices can also produce
outputs at any (fractional) positions, which the reduced-resolution Gaussian blur uses; :func:`box_shrink_matrix`
gives Pillow's box-filter shrink, which pixelation applies the same way. Non-separable kernels with many taps go
through the FFT.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from kornia.filters import filter2d

from fcndepth.errors import ConfigError

BORDER_TYPES = ("replicate", "reflect")
# Kernels with at least this many taps (k_h * k_w) are applied through the FFT.
FFT_MIN_TAPS = 81

#: One tile of an axis filter: ``out[..., out_start:out_stop] = x[..., in_start:in_stop] @ matrix``.
AxisTile = tuple[torch.Tensor, int, int, int, int]


def check_border_type(border_type: str) -> None:
    """Raise ConfigError unless ``border_type`` is one of :data:`BORDER_TYPES`."""
    if border_type not in BORDER_TYPES:
        raise ConfigError(f"border_type: expected one of {BORDER_TYPES}, got {border_type!r}")


def _pad_mode(border_type: str, radius: int, size: int) -> str:
    # torch's reflect padding needs the pad to be smaller than the axis; beyond that fall back to replicate.
    if border_type == "reflect" and radius >= size:
        return "replicate"
    return border_type


def tile_size(radius: int) -> int:
    """Return the output tile length for a kernel of ``radius``: the 2r halo costs at most ~50 % extra work."""
    return max(32, 32 * math.ceil(4 * radius / 32))


def source_index(src: torch.Tensor, n: int, border_type: str) -> torch.Tensor:
    """Return the in-range sample index that index ``src`` of an axis of length ``n`` reads under the border rule."""
    if border_type == "replicate" or n == 1:
        return src.clamp(0, n - 1)
    # reflect (mirror without repeating the edge), folded as often as the kernel needs
    period = 2 * (n - 1)
    src = src.remainder(period)
    return torch.where(src > n - 1, period - src, src)


def axis_tiles(
    weight: Callable[[torch.Tensor], torch.Tensor],
    radius: int,
    n: int,
    positions: torch.Tensor,
    border_type: str,
    tile: int,
    dtype: torch.dtype,
    device: torch.device,
    row_sum: float | None = None,
) -> list[AxisTile]:
    """Return the tiles of the linear map ``out[k] = sum_j weight(j - positions[k]) * x[border(j)]``.

    Args:
        weight: maps float64 offsets ``j - p`` (only those with ``|j - p| <= radius`` are asked) to weights.
        radius: the weight's support.
        n: the axis length of the input.
        positions: (P,) float64 output positions in input pixel units (``arange(n)`` for a plain filter).
        border_type: how indices outside ``[0, n)`` are read.
        tile: outputs per tile.
        dtype, device: of the returned matrices.
        row_sum: if given, each output's weights are scaled to sum to it (a normalised kernel).
    """
    tiles: list[AxisTile] = []
    taps = torch.arange(-radius, radius + 2, dtype=torch.float64)
    for start in range(0, positions.numel(), tile):
        pos = positions[start : start + tile]
        src = torch.floor(pos)[:, None] + taps[None, :]
        offset = src - pos[:, None]
        inside = offset.abs() <= radius + 1e-9
        w = torch.where(inside, weight(offset), torch.zeros_like(offset))
        if row_sum is not None:
            w = w * (row_sum / w.sum(1, keepdim=True))
        idx = source_index(src.long(), n, border_type)
        lo, hi = int(idx[inside].min()), int(idx[inside].max()) + 1
        m = torch.zeros(hi - lo, pos.numel(), dtype=torch.float64)
        cols = torch.arange(pos.numel())[:, None].expand(idx.shape)
        m.index_put_(((idx - lo).clamp(0, hi - lo - 1), cols), w, accumulate=True)
        tiles.append((m.to(dtype=dtype, device=device), lo, hi, start, start + pos.numel()))
    return tiles


def banded_tiles(matrix: torch.Tensor, tile: int) -> list[AxisTile]:
    """Return the tiles of the (n_in, n_out) banded ``matrix`` (``out = x @ matrix``), ``tile`` outputs each."""
    tiles: list[AxisTile] = []
    for start in range(0, matrix.shape[1], tile):
        block = matrix[:, start : start + tile]
        used = block.abs().sum(1).nonzero()[:, 0]
        lo, hi = int(used.min()), int(used.max()) + 1
        tiles.append((block[lo:hi].contiguous(), lo, hi, start, start + block.shape[1]))
    return tiles


def box_shrink_matrix(n_in: int, n_out: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """Return the (n_out, n_in) matrix of a box-filter shrink: each output averages the inputs whose centres fall
    in its footprint ``((i + 0.5) s - s/2, (i + 0.5) s + s/2]``, ``s = n_in / n_out`` (Pillow's ``BOX`` weights)."""
    s = n_in / n_out
    centre = (torch.arange(n_out, dtype=torch.float64) + 0.5) * s
    offset = (torch.arange(n_in, dtype=torch.float64) + 0.5)[None, :] - centre[:, None]
    weights = ((offset > -s / 2) & (offset <= s / 2)).to(torch.float64)
    return (weights / weights.sum(1, keepdim=True)).to(dtype=dtype, device=device)


def kernel_weight(kernel: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
    """Return ``weight(offset)`` for a discrete odd-length kernel (integer offsets, zero outside its support)."""
    k = kernel.detach().to(dtype=torch.float64, device="cpu")
    radius = (k.numel() - 1) // 2

    def weight(offset: torch.Tensor) -> torch.Tensor:
        i = (offset.round().long() + radius).clamp(0, k.numel() - 1)
        return torch.where(offset.abs() <= radius, k[i], torch.zeros_like(offset))

    return weight


def _needs_grad(*tensors: torch.Tensor) -> bool:
    return torch.is_grad_enabled() and any(t.requires_grad for t in tensors)


def apply_last_axis(x: torch.Tensor, tiles: list[AxisTile], clamp_unit: bool = False) -> torch.Tensor:
    """Return the (..., P) result of the tiled linear map on the last axis of ``x`` (contiguous).

    ``clamp_unit`` clamps the result to [0, 1], tile by tile while each tile is still in cache.
    """
    n_out = tiles[-1][4]
    flat = x.reshape(-1, x.shape[-1])
    if _needs_grad(x):
        # out= products are not differentiable; concatenating the tiles is (one extra copy).
        out = torch.cat([flat[:, a:b] @ m for m, a, b, _, _ in tiles], dim=-1)
        if clamp_unit:
            out = out.clamp(0.0, 1.0)
    else:
        out = flat.new_empty(flat.shape[0], n_out)
        for m, a, b, start, stop in tiles:
            tile = torch.mm(flat[:, a:b], m, out=out[:, start:stop])
            if clamp_unit:
                tile.clamp_(0.0, 1.0)
    return out.view(*x.shape[:-1], n_out)


def apply_rows(x: torch.Tensor, tiles: list[AxisTile]) -> torch.Tensor:
    """Return the (B, C, P, W) result of the tiled linear map on axis H of the (B, C, H, W) ``x`` (contiguous)."""
    b, c, h, w = x.shape
    n_out = tiles[-1][4]
    planes = x.reshape(b * c, h, w)
    if _needs_grad(x):
        out = torch.cat([torch.matmul(m.t(), planes[:, a:e, :]) for m, a, e, _, _ in tiles], dim=1)
    else:
        out = planes.new_empty(b * c, n_out, w)
        for m, a, e, start, stop in tiles:
            torch.matmul(m.t(), planes[:, a:e, :], out=out[:, start:stop, :])
    return out.view(b, c, n_out, w)


def separable_filter(
    x: torch.Tensor, kernel_y: torch.Tensor, kernel_x: torch.Tensor, border_type: str = "replicate"
) -> torch.Tensor:
    """Return the (B, C, H, W) batch correlated with ``kernel_y`` along H and ``kernel_x`` along W (contiguous).

    Args:
        x: (B, C, H, W) batch.
        kernel_y, kernel_x: odd-length 1-D kernels.
        border_type: ``"replicate"`` or ``"reflect"``.
    """
    check_border_type(border_type)
    h, w = x.shape[-2:]
    out = x
    for kernel, n, apply in ((kernel_y, h, apply_rows), (kernel_x, w, apply_last_axis)):
        radius = (kernel.numel() - 1) // 2
        positions = torch.arange(n, dtype=torch.float64)
        tiles = axis_tiles(kernel_weight(kernel), radius, n, positions, border_type, tile_size(radius), x.dtype,
                           x.device)
        out = apply(out, tiles)
    return out


def fft_filter2d(x: torch.Tensor, kernel: torch.Tensor, border_type: str = "replicate") -> torch.Tensor:
    """Return the (B, C, H, W) batch correlated with the odd-sized 2-D ``kernel`` (kh, kw) through the FFT."""
    kh, kw = kernel.shape
    ry, rx = (kh - 1) // 2, (kw - 1) // 2
    b, c, h, w = x.shape
    mode = _pad_mode(border_type, max(ry, rx), min(h, w))
    xp = F.pad(x.reshape(b * c, 1, h, w), (rx, rx, ry, ry), mode=mode)[:, 0]
    hp, wp = xp.shape[-2:]
    # Zero-pad to sizes with small prime factors; the linear (not circular) part is what is kept.
    fh, fw = _fast_size(hp), _fast_size(wp)
    # Correlation = convolution with the flipped kernel; place it so output (i, j) reads input (i + ry, j + rx).
    k = torch.zeros(fh, fw, dtype=x.dtype, device=x.device)
    k[:kh, :kw] = kernel.to(x).flip(0, 1)
    spec = torch.fft.rfft2(xp, s=(fh, fw)) * torch.fft.rfft2(k)
    out = torch.fft.irfft2(spec, s=(fh, fw))
    return out[:, 2 * ry : 2 * ry + h, 2 * rx : 2 * rx + w].reshape(b, c, h, w).contiguous()


def _fast_size(n: int) -> int:
    """Return the smallest m >= n whose prime factors are 2, 3 and 5 (fast FFT lengths)."""
    m = n
    while True:
        r = m
        for p in (2, 3, 5):
            while r % p == 0:
                r //= p
        if r == 1:
            return m
        m += 1


def filter2d_auto(x: torch.Tensor, kernel: torch.Tensor, border_type: str = "replicate") -> torch.Tensor:
    """Return ``x`` correlated with the 2-D ``kernel``: kornia's direct ``filter2d`` if small, else the FFT."""
    check_border_type(border_type)
    kh, kw = kernel.shape
    if kh * kw < FFT_MIN_TAPS:
        return filter2d(x, kernel[None].to(x), border_type=border_type)
    return fft_filter2d(x, kernel, border_type)
