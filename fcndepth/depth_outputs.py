"""What ``task=predict`` makes of a depth map: a colour picture, summary figures, the nearest obstacle, a contact sheet.

Depth pictures use a matplotlib colormap on a log scale (``magma_r`` by default: near = warm, pale yellow
and orange; far = dark purple), the same scale as the report figures. The nearest obstacle is measured by
:class:`fcndepth.eval.obstacles.ObstacleRegion` in the lower-central part of the image, where a vehicle or
robot driving straight ahead meets it; :func:`outline_window` draws that window.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LogNorm, Normalize
from PIL import Image, ImageDraw

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.obstacles import ObstacleRegion

COLOUR_SCALES = ("log", "linear")
SHEET_GAP_PX = 4
REGION_RGB = (255, 255, 255)


def depth_norm(min_depth_m: float, max_depth_m: float, scale: str = "log") -> Normalize:
    """Return the matplotlib normalisation of depth colours (``log`` or ``linear`` between the two depths).

    Raises:
        ConfigError: for an unknown scale or a range that is not ``0 < min < max``.
    """
    if scale not in COLOUR_SCALES:
        raise ConfigError(f"task.colour_scale: expected one of {COLOUR_SCALES}, got {scale!r}")
    if not (0 < min_depth_m < max_depth_m and math.isfinite(max_depth_m)):
        raise ConfigError(f"depth colour range: expected 0 < min < max, got {min_depth_m} .. {max_depth_m} m")
    cls = LogNorm if scale == "log" else Normalize
    return cls(vmin=float(min_depth_m), vmax=float(max_depth_m))


def check_colormap(cmap: str) -> str:
    """Return ``cmap`` if matplotlib knows the colormap.

    Raises:
        ConfigError: naming the colormap otherwise.
    """
    if cmap not in colormaps:
        raise ConfigError(f"task.colormap: matplotlib has no colormap {cmap!r} (e.g. magma_r, turbo_r, inferno_r)")
    return cmap


def colorize_depth(depth_m: np.ndarray, norm: Normalize, cmap: str = "magma_r") -> np.ndarray:
    """Return an (H, W, 3) uint8 picture of an (H, W) depth map (values outside the range are clipped to it).

    Raises:
        ShapeError: if ``depth_m`` is not 2-D.
        ConfigError: for a colormap matplotlib does not know.
    """
    depth_m = np.asarray(depth_m, dtype=np.float64)
    if depth_m.ndim != 2:
        raise ShapeError(f"colorize_depth: expected an (H, W) depth map, got shape {depth_m.shape}")
    rgba = colormaps[check_colormap(cmap)](norm(np.clip(depth_m, norm.vmin, norm.vmax)))
    return np.rint(rgba[..., :3] * 255.0).astype(np.uint8)


def depth_summary(depth_m: np.ndarray) -> dict[str, float]:
    """Return ``min_depth_m``, ``median_depth_m`` and ``max_depth_m`` of an (H, W) depth map."""
    depth_m = np.asarray(depth_m, dtype=np.float64)
    return {"min_depth_m": float(depth_m.min()), "median_depth_m": float(np.median(depth_m)),
            "max_depth_m": float(depth_m.max())}


def outline_window(image: np.ndarray, region: ObstacleRegion) -> np.ndarray:
    """Return a copy of an (H, W, 3) uint8 picture with the obstacle window outlined (1 px, white)."""
    out = image.copy()
    rows, cols = region.window(*image.shape[:2])
    r0, r1, c0, c1 = rows.start, rows.stop - 1, cols.start, cols.stop - 1
    out[r0, c0 : c1 + 1] = out[r1, c0 : c1 + 1] = REGION_RGB
    out[r0 : r1 + 1, c0] = out[r0 : r1 + 1, c1] = REGION_RGB
    return out


def colour_bar(width: int, norm: Normalize, cmap: str, height: int = 28) -> np.ndarray:
    """Return an (height, width, 3) uint8 legend: the colour ramp with the near and far depths written under it."""
    ramp_h = max(4, height // 2)
    t = np.linspace(0.0, 1.0, width)
    depth = norm.inverse(t) if isinstance(norm, LogNorm) else norm.vmin + t * (norm.vmax - norm.vmin)
    ramp = np.repeat(colorize_depth(np.asarray(depth)[None, :], norm, cmap), ramp_h, axis=0)
    canvas = Image.new("RGB", (width, height), (255, 255, 255))
    canvas.paste(Image.fromarray(ramp), (0, 0))
    draw = ImageDraw.Draw(canvas)
    draw.text((2, ramp_h + 1), f"near {norm.vmin:g} m", fill=(0, 0, 0))
    far = f"far {norm.vmax:g} m ({'log' if isinstance(norm, LogNorm) else 'linear'} scale)"
    draw.text((max(2, width - 6 * len(far) - 2), ramp_h + 1), far, fill=(0, 0, 0))
    return np.asarray(canvas)


def contact_sheet(rows: Sequence[tuple], legend: np.ndarray | None = None) -> np.ndarray:
    """Return one (H, W, 3) uint8 picture: per frame, its pictures side by side (RGB, depth, ...), a label above.

    Args:
        rows: ``(rgb, depth_colour, label)`` per frame, or more pictures before the label (``task=predict`` adds
            the ground mask of a vertical-world network); all (h, w, 3) uint8 of one size, the same count per frame.
        legend: an (l, W', 3) uint8 strip drawn at the bottom (e.g. :func:`colour_bar`), or None.

    Raises:
        ShapeError: if ``rows`` is empty, the pictures differ in size, or the frames in their number of pictures.
    """
    if not rows:
        raise ShapeError("contact sheet: no frames to draw")
    h, w = rows[0][0].shape[:2]
    n_panels = len(rows[0]) - 1
    label_h = 12
    sheet_w = n_panels * w + (n_panels - 1) * SHEET_GAP_PX
    blocks = []
    for *panels, label in rows:
        if len(panels) != n_panels or any(p.shape != (h, w, 3) for p in panels):
            raise ShapeError(f"contact sheet: every frame needs {n_panels} pictures of ({h}, {w}, 3), got "
                             f"{[p.shape for p in panels]}")
        strip = Image.new("RGB", (sheet_w, label_h), (255, 255, 255))
        ImageDraw.Draw(strip).text((2, 0), label, fill=(0, 0, 0))
        gap = np.full((h, SHEET_GAP_PX, 3), 255, np.uint8)
        side_by_side = [panels[0]]
        for panel in panels[1:]:
            side_by_side += [gap, panel]
        blocks += [np.asarray(strip), np.concatenate(side_by_side, axis=1),
                   np.full((SHEET_GAP_PX, sheet_w, 3), 255, np.uint8)]
    if legend is not None:
        padded = np.full((legend.shape[0], sheet_w, 3), 255, np.uint8)
        lw = min(legend.shape[1], sheet_w)
        padded[:, :lw] = legend[:, :lw]
        blocks.append(padded)
    return np.concatenate(blocks, axis=0)
