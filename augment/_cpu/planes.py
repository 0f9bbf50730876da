"""CPU engine for 2-D kernels: OpenCV's direct ``filter2D`` on each image plane, in threads.

On a CPU batch that needs no gradient, motion and defocus blur go through OpenCV instead of a depthwise
convolution or the FFT. OpenCV's direct filter visits only a kernel's non-zero taps, so a motion-blur line of
``L`` pixels costs about ``2 L`` taps per pixel, not ``L^2``; but from a kernel area of 130 it switches to its
DFT (several times slower for sparse kernels). Larger kernels are therefore cut into tiles of at most
:data:`TILE_AREA` taps (:func:`kernel_tiles`): the plane is padded once by the kernel's radius, each tile
is one direct ``filter2D`` on the shifted window of the padded plane that it reads, and the tiles' results are
summed. This is the exact correlation (each output is the same sum of products, in another order).

The defocus disk has hundreds of non-zero taps, but each of its rows is a run of ones: on running sums along
each row (:func:`disk_blur_planes`) a row costs two taps, so a radius-10 disk costs 42 taps plus the small
separable Gaussian that smooths its edge.

Planes are independent, so they are spread over as many Python threads as PyTorch has intra-op threads
(OpenCV releases the GIL while it filters); OpenCV's own thread pool is set to one thread meanwhile. The input
range check runs in the same pass, plane by plane (``check_name``); shape, dtype and border rule are the op's to
check (:func:`fcndepth.augment.params.check_layout`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator

import cv2
import numpy as np
import torch

from fcndepth.errors import ShapeError
from fcndepth.speed.threads import thread_map

#: Largest tile side of a kernel that OpenCV filters directly in one call: 11 x 11 (121 taps) stays below its DFT
#: switch at an area of 130.
TILE = 11
#: Largest tile area of :func:`kernel_tiles` (taps), below OpenCV's DFT switch at 130.
TILE_AREA = 126
BORDERS = {"replicate": cv2.BORDER_REPLICATE, "reflect": cv2.BORDER_REFLECT_101}


def eligible(x: torch.Tensor) -> bool:
    """Return True where the OpenCV engine applies: a float32/float64 CPU batch that needs no gradient."""
    return (x.device.type == "cpu" and x.dtype in (torch.float32, torch.float64)
            and not (torch.is_grad_enabled() and x.requires_grad))


@contextlib.contextmanager
def _opencv_single_thread() -> Iterator[None]:
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def map_planes(fn: Callable[[np.ndarray, np.ndarray], None], x: torch.Tensor, clamp_unit: bool | str = False,
               check_name: str | None = None) -> torch.Tensor:
    """Return a new (B, C, H, W) tensor whose planes are ``fn(src, dst)`` of ``x``'s, in threads.

    A channels-last batch is handed over image by image as interleaved (H, W, C) arrays, which OpenCV filters
    channel by channel, and the result keeps that layout; any other batch plane by plane as (H, W) arrays of its
    contiguous (B, C, H, W) form. ``clamp_unit`` clips each finished array to [0, 1] in the same thread, while it is
    still in cache (``"upper"``: only to 1, for non-negative kernels on [0, 1] input). ``check_name`` checks, array
    by array in the same threads, that ``x`` lies in [0, 1] (NaN fails), and raises ``check_image``'s error for
    ``check_name`` after the pass (the result is then discarded).

    Raises:
        ShapeError: with ``check_name``, for values outside [0, 1].
    """
    b, c, h, w = x.shape
    if c > 1 and x.is_contiguous(memory_format=torch.channels_last):
        src = x.detach()
        out = torch.empty_like(src)  # keeps channels-last
        units = b
        src_units, dst_units = src.permute(0, 2, 3, 1).numpy(), out.permute(0, 2, 3, 1).numpy()
    else:
        src = x.detach().contiguous()
        out = torch.empty_like(src)
        units = b * c
        src_units, dst_units = src.view(units, h, w).numpy(), out.view(units, h, w).numpy()
    extrema = np.zeros((units, 2), dtype=np.float64)

    def one(i: int) -> None:
        if check_name is not None and src_units[i].size:
            extrema[i] = src_units[i].min(), src_units[i].max()
        fn(src_units[i], dst_units[i])
        if clamp_unit == "upper":
            # A non-negative kernel on [0, 1] input cannot go below 0 (a sum of non-negative products), only
            # above 1 by rounding: one cheap pass instead of a two-sided clip.
            if dst_units[i].dtype == np.float32:
                cv2.threshold(dst_units[i], 1.0, 1.0, cv2.THRESH_TRUNC, dst=dst_units[i])
            else:
                np.minimum(dst_units[i], 1.0, out=dst_units[i])
        elif clamp_unit:
            np.clip(dst_units[i], 0.0, 1.0, out=dst_units[i])

    with _opencv_single_thread():
        thread_map(one, units)
    if check_name is not None and units:
        lo, hi = float(extrema[:, 0].min()), float(extrema[:, 1].max())
        if not (lo >= 0.0 and hi <= 1.0) or np.isnan(extrema).any():
            if np.isnan(extrema).any():
                lo = hi = float("nan")
            raise ShapeError(f"{check_name}: expected values in [0, 1], got range [{lo:.4g}, {hi:.4g}]")
    return out


def kernel_tiles(kernel: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """Return ``(row offset, column offset, tile)`` covering ``kernel``'s non-zeros with few direct-filter tiles.

    Every tile has an area of at most :data:`TILE_AREA` taps (below OpenCV's DFT switch) and is cropped to the
    bounding box of its non-zeros. Each tile costs one pass over the plane, so among the grids of tiles of
    ``th`` rows by ``TILE_AREA // th`` columns the one with the fewest non-empty tiles is taken (a 13 x 14
    defocus kernel: two strips of rows, where 11 x 11 squares need four). Summing the tiles at their offsets
    gives back ``kernel``.
    """
    kh, kw = kernel.shape
    nonzero = kernel != 0
    best: list[tuple[int, int, np.ndarray]] | None = None
    for th in range(1, min(kh, TILE_AREA) + 1):
        tw = min(kw, TILE_AREA // th)
        tiles = []
        for r in range(0, kh, th):
            for c in range(0, kw, tw):
                rows, cols = np.nonzero(nonzero[r:r + th, c:c + tw])
                if rows.size:
                    r0, c0 = r + int(rows.min()), c + int(cols.min())
                    r1, c1 = r + int(rows.max()) + 1, c + int(cols.max()) + 1
                    tiles.append((r0, c0, np.ascontiguousarray(kernel[r0:r1, c0:c1])))
        if best is None or len(tiles) < len(best):
            best = tiles
    return best or []


def _correlate_valid(padded: np.ndarray, tiles: list[tuple[int, int, np.ndarray]], h: int, w: int,
                     dst: np.ndarray | None = None) -> np.ndarray:
    """Return the (h, w) valid correlation of ``padded`` with the tiled kernel, written into ``dst`` if given.

    Without ``dst`` the result is a view into the first tile's output (no copy).
    """
    acc = None
    for r, c, tile in tiles:
        th, tw = tile.shape
        # With the anchor at the tile's corner, output (y, x) reads window rows y..y+th-1, columns x..x+tw-1:
        # every read the h x w outputs make lies inside the window, so OpenCV's border rule is never used.
        window = padded[r:r + h + th - 1, c:c + w + tw - 1]
        part = cv2.filter2D(window, -1, tile, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT)[:h, :w]
        if part.ndim < window.ndim:  # OpenCV drops a trailing axis of length 1
            part = part[..., None]
        if acc is None:
            acc = part
        else:
            acc += part
    if acc is None:
        acc = np.zeros((h, w, *padded.shape[2:]), dtype=padded.dtype)
    if dst is not None:
        dst[...] = acc
        return dst
    return acc


def correlate_planes(x: torch.Tensor, kernel: torch.Tensor, border_type: str = "replicate",
                     clamp_unit: bool | str = False, check_name: str | None = None) -> torch.Tensor:
    """Return the (B, C, H, W) batch ``x`` correlated with the odd-sized 2-D ``kernel`` (OpenCV, on the CPU).

    The result is the correlation under the border rule (``replicate`` or ``reflect``, mirror without repeating
    the edge), equal to kornia's ``filter2d`` up to float rounding; see the module docstring for the tiling.
    ``clamp_unit`` clips the result to [0, 1]; ``check_name`` checks the input range (:func:`map_planes`).
    """
    k = kernel.detach().to(device="cpu", dtype=x.dtype).numpy()
    if clamp_unit and bool((k >= 0).all()):
        clamp_unit = "upper"
    kh, kw = k.shape
    ry, rx = (kh - 1) // 2, (kw - 1) // 2
    border = BORDERS[border_type]
    h, w = x.shape[-2:]
    if kh <= TILE and kw <= TILE:
        return map_planes(lambda s, d: cv2.filter2D(s, -1, k, dst=d, borderType=border), x, clamp_unit,
                          check_name)
    tiles = kernel_tiles(k)

    def run(src: np.ndarray, dst: np.ndarray) -> None:
        padded = cv2.copyMakeBorder(src, ry, ry, rx, rx, border)
        _correlate_valid(padded, tiles, h, w, dst)

    return map_planes(run, x, clamp_unit, check_name)


def separable_planes(x: torch.Tensor, kernel_y: torch.Tensor, kernel_x: torch.Tensor, border_type: str = "replicate",
                     clamp_unit: bool | str = False, check_name: str | None = None) -> torch.Tensor:
    """Return ``x`` correlated with ``kernel_y`` along H and ``kernel_x`` along W (OpenCV ``sepFilter2D``).

    The exact separable correlation under the border rule, up to float rounding; options as
    :func:`correlate_planes`.
    """
    ky = kernel_y.detach().to(device="cpu", dtype=x.dtype).numpy()
    kx = kernel_x.detach().to(device="cpu", dtype=x.dtype).numpy()
    if clamp_unit and bool((ky >= 0).all() and (kx >= 0).all()):
        clamp_unit = "upper"
    border = BORDERS[border_type]
    return map_planes(lambda s, d: cv2.sepFilter2D(s, -1, kx, ky, dst=d, borderType=border), x, clamp_unit,
                      check_name)


def disk_offsets(radius: float) -> list[tuple[int, int]]:
    """Return ``(dy, a)`` for each row of the binary disk ``dx^2 + dy^2 <= radius^2``: it spans ``|dx| <= a``."""
    reach = math.ceil(radius)
    rows = []
    for dy in range(-reach, reach + 1):
        left = radius * radius - dy * dy
        if left < 0:
            continue
        a = math.isqrt(int(left))
        while (a + 1) ** 2 <= left:
            a += 1
        while a * a > left:
            a -= 1
        rows.append((dy, a))
    return rows


def disk_blur_planes(x: torch.Tensor, radius: float, smooth: torch.Tensor, border_type: str,
                     check_name: str | None = None) -> torch.Tensor:
    """Return ``x`` correlated with the normalised ``disk ⊛ (smooth ⊗ smooth)`` (``disk_kernel``), in [0, 1].

    Args:
        x: (B, C, H, W) CPU batch in [0, 1].
        radius: disk radius in pixels (the binary disk ``dx^2 + dy^2 <= r^2``).
        smooth: the odd 1-D normalised Gaussian that smooths the disk's edge (``[1]`` for none).
        border_type: ``replicate`` or ``reflect``.
        check_name: check the input range as :func:`map_planes` does.

    Each disk row is two taps on running sums along the rows, then the separable smoothing follows; the
    composition is the smoothed-disk kernel because ``disk_kernel``'s array holds the full support of
    ``disk ⊛ smooth``. The running sums are taken in float64 of the plane less 0.5 (small magnitudes), from
    OpenCV's integral image; for a float32 batch they are then rounded to float32 for OpenCV's vectorised
    filter (float64 filtering is far slower; docs/performance.md), which keeps the result within 1e-5 of the
    exact blur (tests/augment/test_blur.py).
    """
    border = BORDERS[border_type]
    h, w = x.shape[-2:]
    dtype = np.float32 if x.dtype == torch.float32 else np.float64
    g = smooth.detach().to(device="cpu", dtype=torch.float64).numpy().astype(dtype)
    gr = (g.size - 1) // 2
    rows = disk_offsets(radius)
    count = float(sum(2 * a + 1 for _, a in rows))
    reach = max(abs(dy) for dy, _ in rows)
    width = max(a for _, a in rows)
    # Running sums S[:, j] = sum of p[:, :j] on the plane padded by (reach + gr, width + gr): the disk row
    # (dy, a) centred at column x sums S[y + dy, x + a + 1] - S[y + dy, x - a] (padded coordinates).
    sparse = np.zeros((2 * reach + 1, 2 * width + 2), dtype=np.float64)
    for dy, a in rows:
        sparse[dy + reach, width + a + 1] += 1.0 / count
        sparse[dy + reach, width - a] -= 1.0 / count
    tiles = [(r, c, t.astype(dtype)) for r, c, t in kernel_tiles(sparse)]
    pad_y, pad_x = reach + gr, width + gr

    def run(src: np.ndarray, dst: np.ndarray) -> None:
        padded = cv2.copyMakeBorder(src, pad_y, pad_y, pad_x, pad_x, border)
        if padded.ndim < src.ndim:  # OpenCV drops a trailing axis of length 1
            padded = padded[..., None]
        padded -= 0.5
        # Row running sums from OpenCV's float64 integral image (row y's sums are the difference of integral
        # rows y + 1 and y; an exact float64 subtraction of sums below 1e6 before the rounding to ``dtype``).
        # Faster than np.cumsum along the rows, and it runs in parallel, which np.cumsum barely does.
        integral = cv2.integral(padded, sdepth=cv2.CV_64F)
        if integral.ndim < padded.ndim:
            integral = integral[..., None]
        sums = np.empty((padded.shape[0], padded.shape[1] + 1, *padded.shape[2:]), dtype=dtype)
        np.subtract(integral[1:], integral[:-1], out=sums, casting="same_kind")
        # the disk means (less 0.5) on the (h + 2 gr, w + 2 gr) region that the smoothing reads
        disk = _correlate_valid(sums, tiles, h + 2 * gr, w + 2 * gr)
        if gr:  # the smoothing sums to 1, so adding 0.5 after it (delta) restores the offset
            depth = cv2.CV_32F if dtype == np.float32 else cv2.CV_64F
            smoothed = cv2.sepFilter2D(disk, depth, g, g, anchor=(0, 0), delta=0.5, borderType=cv2.BORDER_CONSTANT)
            if smoothed.ndim < disk.ndim:
                smoothed = smoothed[..., None]
            # Rounding in the running sums can leave values a few 1e-8 outside [0, 1]: clip while copying out.
            np.clip(smoothed[:h, :w], 0.0, 1.0, out=dst)
        else:
            disk += 0.5
            np.clip(disk, 0.0, 1.0, out=dst)

    return map_planes(run, x, check_name=check_name)
