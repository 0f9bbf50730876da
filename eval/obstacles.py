"""Obstacle measures from a depth map: the nearest obstacle per image sector, alarms, and how a frame is scored.

**Sectors** (the robot's view). The image is cut into ``sectors`` vertical strips of equal width, numbered
**0-based from the left**. In each, the nearest obstacle is the ``percentile`` (5th: a few stray pixels do not
decide) of the depth over the strip's obstacle pixels, NaN where fewer than ``min_pixels`` qualify. A pixel is an
obstacle pixel when its depth lies in (0, ``max_distance_m``) (a depth map's far cap at the limit is no obstacle)
and

- on the virtual city, its class is an obstacle class (:data:`fcndepth.virtual_city.classes.OBSTACLE_CLASSES`:
  building, pole, tree, car, overhead, wall; not ground, road, sidewalk or sky): the same pixels for the
  prediction and the truth, so the measure scores depth, not segmentation;
- on real frames, its point rises more than ``min_height_m`` above a flat road ``camera_height_m`` below a level
  camera: with camera-z depth ``z`` at row ``v``, the height is ``camera_height_m - (v - c_y)·z / f_y``
  (:func:`height_above_ground_m`). The rule is applied to each depth map on its own, with its own K: LiDAR at
  the frame's resolution for the truth, the prediction back-projected at the network's; only rows the LiDAR
  covers count in either. A road that slopes up counts as an obstacle far ahead in both.

**Alarms.** "An obstacle closer than X m" is raised in a sector when its nearest obstacle is below X. A true
alarm raised by the prediction is a hit; precision and recall are pooled over every (frame, sector).

**Object distances** are in :mod:`fcndepth.eval.object_distance`; :class:`FrameTruth` holds a frame's truth of
both measures, built once and scored for any number of predictions by :func:`score_frame`. Accumulating and
writing tables: :mod:`fcndepth.eval.obstacle_report`. For a frame without truth (``task=predict``) the sector
view of a prediction alone is :func:`sector_view`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.eval.object_distance import ROAD_USERS, ObjectTruth, estimate_distance_m

RANGE_BINS_M = (0.0, 10.0, 20.0, 40.0, 80.0)


def _floats(value: Sequence[float], key: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"obstacles.{key}: expected a list of numbers, got {value!r}") from exc


@dataclass(frozen=True)
class ObstacleSettings:
    """The knobs of the obstacle measures (``conf/obstacles/default.yaml``; the module docstrings say how each acts).

    Attributes:
        sectors: vertical image strips.
        percentile: the near percentile of depth in a strip that is its nearest obstacle, in [0, 100].
        min_pixels: the fewest obstacle pixels (LiDAR points on real frames) that make a strip's obstacle.
        camera_height_m: the camera's height above a flat road (real frames; KITTI: 1.65 m).
        min_height_m: the least height above that road that makes an obstacle pixel (real frames).
        max_distance_m: the limit of obstacle depths (exclusive) and of object distances: objects farther are
            left out, estimates are clipped to it (as the depth metrics clip predictions to their cap).
        alarm_thresholds_m: the X of the "obstacle closer than X m" alarms.
        sweep_alarm_m: the threshold whose alarm precision and recall the sweep tables show.
        road_users: the KITTI label types whose distances are measured.
        max_truncation: labels truncated this much or more are left out.
        max_occlusion: labels occluded more than this are left out (0 visible .. 3 unknown).
        min_lidar_points: fewer LiDAR points in a box fall back to the box geometry.
        box_core: the central share of a 2D box read for that fallback, in (0, 1].
        instance_classes: the virtual-city classes whose object instances are measured.
        min_instance_pixels: instances with fewer valid pixels are left out.
        range_bins_m: edges of the true-distance bins of the object tables.
    """

    sectors: int = 8
    percentile: float = 5.0
    min_pixels: int = 10
    camera_height_m: float = 1.65
    min_height_m: float = 0.3
    max_distance_m: float = 80.0
    alarm_thresholds_m: tuple[float, ...] = (5.0, 10.0, 20.0)
    sweep_alarm_m: float = 10.0
    road_users: tuple[str, ...] = ROAD_USERS
    max_truncation: float = 0.5
    max_occlusion: int = 1
    min_lidar_points: int = 5
    box_core: float = 0.5
    instance_classes: tuple[str, ...] = ("car", "pole", "tree", "person")
    min_instance_pixels: int = 10
    range_bins_m: tuple[float, ...] = RANGE_BINS_M

    def __post_init__(self) -> None:
        # YAML lists arrive as ListConfig: keep tuples, so the settings hash and compare as values.
        for key in ("alarm_thresholds_m", "range_bins_m"):
            object.__setattr__(self, key, _floats(getattr(self, key), key))
        for key in ("road_users", "instance_classes"):
            object.__setattr__(self, key, tuple(str(v) for v in getattr(self, key)))
        checks = [
            ("sectors", int(self.sectors) >= 1, "an integer >= 1"),
            ("percentile", 0.0 <= float(self.percentile) <= 100.0, "a value in [0, 100]"),
            ("min_pixels", int(self.min_pixels) >= 1, "an integer >= 1"),
            ("camera_height_m", float(self.camera_height_m) > 0, "a positive height"),
            ("min_height_m", float(self.min_height_m) >= 0, "a height >= 0"),
            ("max_distance_m", float(self.max_distance_m) > 0, "a positive distance"),
            ("alarm_thresholds_m", len(self.alarm_thresholds_m) > 0 and min(self.alarm_thresholds_m) > 0,
             "a non-empty list of positive distances"),
            ("sweep_alarm_m", float(self.sweep_alarm_m) in self.alarm_thresholds_m, "one of alarm_thresholds_m"),
            ("max_truncation", 0.0 < float(self.max_truncation) <= 1.0, "a value in (0, 1]"),
            ("min_lidar_points", int(self.min_lidar_points) >= 1, "an integer >= 1"),
            ("box_core", 0.0 < float(self.box_core) <= 1.0, "a value in (0, 1]"),
            ("min_instance_pixels", int(self.min_instance_pixels) >= 1, "an integer >= 1"),
            ("range_bins_m", len(self.range_bins_m) >= 2 and all(
                a < b for a, b in zip(self.range_bins_m, self.range_bins_m[1:])), "at least two increasing edges"),
        ]
        for key, ok, expected in checks:
            if not ok:
                raise ConfigError(f"obstacles.{key}: expected {expected}, got {getattr(self, key)!r}")

    def describe(self) -> str:
        """Return the protocol in one line, for table captions."""
        return (f"{self.sectors} sectors (0 = leftmost), nearest obstacle = {self.percentile:g}th percentile of "
                f"obstacle-pixel depth (>= {self.min_pixels} pixels, < {self.max_distance_m:g} m); alarms at "
                f"{', '.join(f'{x:g}' for x in self.alarm_thresholds_m)} m; objects within "
                f"{self.max_distance_m:g} m: median depth at the truth's pixels, clipped to {self.max_distance_m:g} m")


def check_depth(depth_m: np.ndarray, what: str) -> np.ndarray:
    """Return ``depth_m`` as a float64 (H, W) array, or raise ShapeError naming ``what``."""
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise ShapeError(f"{what}: expected an (H, W) depth map, got shape {depth.shape}")
    return depth


def height_above_ground_m(depth_m: np.ndarray, K: np.ndarray, camera_height_m: float) -> np.ndarray:
    """Return each pixel's height above a flat road ``camera_height_m`` below a level camera (m).

    Shape:
        depth_m: (H, W) camera z; K: (3, 3); returns (H, W).

    Raises:
        ShapeError: if ``depth_m`` is not 2-D or ``K`` not (3, 3).
    """
    depth = check_depth(depth_m, "height_above_ground_m")
    K = np.asarray(K, dtype=np.float64) if K is not None else None
    if K is None or K.shape != (3, 3):
        raise ShapeError(f"height above the road: needs intrinsics K of shape (3, 3), got "
                         f"{None if K is None else K.shape}")
    v = np.arange(depth.shape[0], dtype=np.float64)[:, None]
    return camera_height_m - (v - K[1, 2]) * depth / K[1, 1]


def row_window(height: int, rows: tuple[float, float]) -> np.ndarray:
    """Return the (height, 1) bool mask of rows whose centre lies in the ``rows`` fractions [top, bottom]."""
    centres = (np.arange(height) + 0.5) / height
    return ((centres >= rows[0]) & (centres <= rows[1]))[:, None]


def above_ground_mask(depth_m: np.ndarray, K: np.ndarray, settings: ObstacleSettings, valid: np.ndarray | None = None,
                      rows: tuple[float, float] = (0.0, 1.0)) -> np.ndarray:
    """Return the (H, W) bool mask of obstacle pixels by the height rule (module docstring), within ``rows``."""
    depth = check_depth(depth_m, "above_ground_mask")
    ok = np.isfinite(depth) & (depth > 0) & (depth < settings.max_distance_m) & row_window(depth.shape[0], rows)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    return ok & (height_above_ground_m(depth, K, settings.camera_height_m) > settings.min_height_m)


def sector_edges(width: int, sectors: int) -> np.ndarray:
    """Return the (sectors + 1,) column edges of the strips: sector ``k`` is columns ``edges[k]:edges[k + 1]``."""
    return np.rint(np.linspace(0, width, int(sectors) + 1)).astype(np.int64)


def nearest_depth_m(depth_m: np.ndarray, mask: np.ndarray, percentile: float, min_pixels: int) -> tuple[float, int]:
    """Return ``(the percentile of depth over mask, pixel count)``: NaN where fewer than ``min_pixels``."""
    values = np.asarray(depth_m, dtype=np.float64)[np.asarray(mask, dtype=bool)]
    if values.size < int(min_pixels):
        return math.nan, int(values.size)
    return float(np.percentile(values, percentile)), int(values.size)


def sector_nearest_m(depth_m: np.ndarray, mask: np.ndarray,
                     settings: ObstacleSettings) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(nearest_m, pixels)`` per sector, each (sectors,): NaN where a sector has too few obstacle pixels.

    Raises:
        ShapeError: if ``depth_m`` is not 2-D or ``mask`` has another shape.
    """
    depth = check_depth(depth_m, "sector_nearest_m")
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape:
        raise ShapeError(f"sector_nearest_m: mask has shape {mask.shape}, depth {depth.shape}")
    edges = sector_edges(depth.shape[1], settings.sectors)
    found = [nearest_depth_m(depth[:, a:b], mask[:, a:b], settings.percentile, settings.min_pixels)
             for a, b in itertools.pairwise(edges)]
    return np.array([f[0] for f in found]), np.array([f[1] for f in found], dtype=np.int64)


def alarm_counts(true_m: np.ndarray, pred_m: np.ndarray, threshold_m: float) -> dict[str, int]:
    """Return ``tp``, ``fp``, ``fn``, ``tn`` of "obstacle closer than threshold" alarms over paired sectors.

    NaN (no obstacle) never raises an alarm.
    """
    true_alarm = np.nan_to_num(np.asarray(true_m, dtype=np.float64), nan=np.inf) < threshold_m
    pred_alarm = np.nan_to_num(np.asarray(pred_m, dtype=np.float64), nan=np.inf) < threshold_m
    return {"tp": int((true_alarm & pred_alarm).sum()), "fp": int((~true_alarm & pred_alarm).sum()),
            "fn": int((true_alarm & ~pred_alarm).sum()), "tn": int((~true_alarm & ~pred_alarm).sum())}


@dataclass
class FrameTruth:
    """A frame's obstacle truth, and the rule that finds a prediction's obstacle pixels.

    Attributes:
        name: the frame's name.
        objects: the measured objects.
        truth_hw: the (height, width) the objects' pixels refer to.
        sector_true_m: the true nearest obstacle per sector (NaN: none).
        class_mask: the virtual city's obstacle-class pixels at the prediction's resolution, or None.
        K: intrinsics at the prediction's resolution for the height rule (real frames), or None.
        rows: the share of the image height the truth covers, (top, bottom) fractions.

    Shape:
        sector_true_m: (sectors,); class_mask: (H, W) bool; K: (3, 3).
    """

    name: str
    objects: list[ObjectTruth]
    truth_hw: tuple[int, int]
    sector_true_m: np.ndarray
    class_mask: np.ndarray | None = None
    K: np.ndarray | None = None
    rows: tuple[float, float] = (0.0, 1.0)


@dataclass
class FrameScore:
    """A prediction read against a :class:`FrameTruth`: one estimate per object and the nearest per sector."""

    name: str
    objects: list[tuple[ObjectTruth, float]] = field(default_factory=list)
    sector_true_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sector_pred_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


def prediction_obstacle_mask(pred_m: np.ndarray, truth: FrameTruth, settings: ObstacleSettings) -> np.ndarray:
    """Return the (H, W) obstacle pixels of a prediction under the rule ``truth`` names.

    Raises:
        ShapeError: if the class mask and the prediction differ in shape, or neither rule is given.
    """
    pred = check_depth(pred_m, "prediction_obstacle_mask")
    if truth.class_mask is not None:
        if truth.class_mask.shape != pred.shape:
            raise ShapeError(f"frame {truth.name}: class mask {truth.class_mask.shape} and prediction {pred.shape} "
                             "differ in shape")
        return truth.class_mask & np.isfinite(pred) & (pred > 0) & (pred < settings.max_distance_m)
    if truth.K is None:
        raise ShapeError(f"frame {truth.name}: its truth gives neither a class mask nor intrinsics K")
    return above_ground_mask(pred, truth.K, settings, rows=truth.rows)


def score_frame(pred_m: np.ndarray, truth: FrameTruth, settings: ObstacleSettings) -> FrameScore:
    """Return the prediction's object estimates and per-sector nearest obstacles for one frame."""
    pred = check_depth(pred_m, f"frame {truth.name}")
    sector_pred, _ = sector_nearest_m(pred, prediction_obstacle_mask(pred, truth, settings), settings)
    objects = [(obj, estimate_distance_m(pred, obj, truth.truth_hw, settings.max_distance_m)) for obj in truth.objects]
    return FrameScore(truth.name, objects, np.asarray(truth.sector_true_m, dtype=np.float64), sector_pred)


@dataclass
class SectorView:
    """What :func:`sector_view` sees in one depth map: strips, their nearest obstacles and alarms.

    Shape:
        edges: (sectors + 1,) columns; nearest_m, pixels: (sectors,); alarms: threshold -> (sectors,) bool.
    """

    edges: np.ndarray
    nearest_m: np.ndarray
    pixels: np.ndarray
    alarms: dict[float, np.ndarray]


def sector_view(depth_m: np.ndarray, settings: ObstacleSettings, K: np.ndarray | None = None,
                class_id: np.ndarray | None = None, obstacle_class_ids: Sequence[int] = ()) -> SectorView:
    """Return the sector view of one depth map without truth (for drawing sector bars, ``task=predict``).

    The height rule with ``K`` is used, or, where ``class_id`` is given, the classes in ``obstacle_class_ids``.

    Raises:
        ShapeError: if neither K nor class ids are given, or they do not fit the depth map.
    """
    depth = check_depth(depth_m, "sector_view")
    if class_id is not None:
        class_id = np.asarray(class_id)
        if class_id.shape != depth.shape:
            raise ShapeError(f"sector_view: class ids have shape {class_id.shape}, depth {depth.shape}")
        mask = np.isin(class_id, list(obstacle_class_ids)) & (depth > 0) & (depth < settings.max_distance_m)
    else:
        mask = above_ground_mask(depth, K, settings)
    nearest, pixels = sector_nearest_m(depth, mask, settings)
    alarms = {x: np.nan_to_num(nearest, nan=np.inf) < x for x in settings.alarm_thresholds_m}
    return SectorView(sector_edges(depth.shape[1], settings.sectors), nearest, pixels, alarms)


@dataclass(frozen=True)
class ObstacleRegion:
    """``task=predict``'s one-number measure: the nearest obstacle in one window of the image (``task.obstacle``).

    A pixel counts when it lies in the window (``rows`` and ``cols`` as fractions of the height and width;
    default: the lower half, central third), its depth is positive and at most ``max_distance_m`` (None: any),
    and it rises more than ``min_height_m`` above the flat road of :func:`height_above_ground_m` (None: the road
    test is dropped). The distance is :func:`nearest_depth_m` of those pixels, NaN under ``min_pixels``: the
    sector measure restricted to one window.

    Attributes:
        rows: (top, bottom) fractions of the image height, 0 <= top < bottom <= 1.
        cols: (left, right) fractions of the image width.
        camera_height_m: height of the camera above the road (KITTI: 1.65 m).
        min_height_m: the least height above the road that makes an obstacle, or None.
        max_distance_m: the farthest depth that can be an obstacle, or None (no limit).
        percentile: in [0, 100].
        min_pixels: the fewest obstacle pixels that make a detection.
    """

    rows: tuple[float, float] = (0.5, 1.0)
    cols: tuple[float, float] = (1 / 3, 2 / 3)
    camera_height_m: float = 1.65
    min_height_m: float | None = 0.3
    max_distance_m: float | None = 80.0
    percentile: float = 5.0
    min_pixels: int = 10

    def __post_init__(self) -> None:
        for key in ("rows", "cols"):
            value = tuple(float(v) for v in getattr(self, key))
            if len(value) != 2 or not (0.0 <= value[0] < value[1] <= 1.0):
                raise ConfigError(f"task.obstacle.{key}: expected [start, end] fractions with 0 <= start < end <= 1, "
                                  f"got {list(getattr(self, key))}")
            object.__setattr__(self, key, value)
        if not self.camera_height_m > 0:
            raise ConfigError(f"task.obstacle.camera_height_m: expected a positive height, got {self.camera_height_m}")
        if self.max_distance_m is not None and not self.max_distance_m > 0:
            raise ConfigError(f"task.obstacle.max_distance_m: expected a positive depth or null, "
                              f"got {self.max_distance_m}")
        if not 0.0 <= self.percentile <= 100.0:
            raise ConfigError(f"task.obstacle.percentile: expected a value in [0, 100], got {self.percentile}")
        if int(self.min_pixels) < 1:
            raise ConfigError(f"task.obstacle.min_pixels: expected at least 1, got {self.min_pixels}")

    def window(self, height: int, width: int) -> tuple[slice, slice]:
        """Return the (rows, cols) slices of the window in an image of ``height`` × ``width`` (at least one pixel)."""
        def span(fractions: tuple[float, float], size: int) -> slice:
            start = min(round(fractions[0] * size), size - 1)
            return slice(start, max(min(round(fractions[1] * size), size), start + 1))

        return span(self.rows, height), span(self.cols, width)

    def mask(self, depth_m: np.ndarray, K: np.ndarray | None) -> np.ndarray:
        """Return the (H, W) bool mask of obstacle pixels of a depth map.

        Raises:
            ShapeError: if ``depth_m`` is not 2-D, or the road test needs a ``K`` that is missing or not (3, 3).
        """
        depth = check_depth(depth_m, "obstacle mask")
        rows, cols = self.window(*depth.shape)
        inside = np.zeros(depth.shape, dtype=bool)
        inside[rows, cols] = True
        inside &= np.isfinite(depth) & (depth > 0)
        if self.max_distance_m is not None:
            inside &= depth <= self.max_distance_m
        if self.min_height_m is None:
            return inside
        return inside & (height_above_ground_m(depth, K, self.camera_height_m) > self.min_height_m)

    def nearest_m(self, depth_m: np.ndarray, K: np.ndarray | None) -> tuple[float, int]:
        """Return ``(distance_m, n_pixels)``: the nearest obstacle (NaN if none) and how many pixels make it."""
        return nearest_depth_m(depth_m, self.mask(depth_m, K), self.percentile, self.min_pixels)
