"""Object distances: each labelled road user's (or rendered object's) true distance, and a depth map's estimate.

The truth of an object is a set of pixels and a distance; the estimate of any depth map is the same statistic
of that map at those pixels, so a model and a baseline are read exactly where the truth was measured.

- **KITTI road users** (``label_2``: :data:`ROAD_USERS`, truncation below ``max_truncation``, occlusion at most
  ``max_occlusion``). Boxes live in the rectified camera-0 frame (x right, y down, z forward): ``location`` is
  the centre of the box's *bottom* face, ``dimensions`` are (h, w, l), and ``rotation_y`` turns the box about
  the y axis, so that its length axis points along ``(cos ry, 0, -sin ry)``. A LiDAR point lies inside when its
  offset ``d`` from the location, turned into the box's own axes, has ``|d_l| <= l/2``, ``|d_w| <= w/2`` and
  ``-h <= d_y <= 0``. The truth is the **median camera-2 z of the points inside** (source ``"lidar"``), read at
  the pixels those points land on. With fewer than ``min_lidar_points`` points (far, small or hidden objects)
  the box itself gives the truth (source ``"box"``): the camera z of the centre of its nearest vertical face,
  ``z - max(|sin ry|·l/2, |cos ry|·w/2)`` (the face a depth map sees, not the box centre, which lies up to
  half a car length behind it), read over the central ``box_core`` share of the 2D box in each direction (its
  edges hold background). An object whose pixels all fall outside the image is left out.
- **Virtual-city instances** (source ``"instance"``): the median true depth over an instance's valid pixels,
  for instances whose most frequent class is one of ``instance_classes`` with at least ``min_pixels`` pixels.

The estimate is the **median** of the predicted depth over the object's pixels, clipped to ``max_depth_m`` where
given (as the depth metrics clip predictions to their cap: a far cap of 200 m above the horizon reads as the
protocol's 80 m); a prediction at another resolution is read bilinearly where
``F.interpolate(..., align_corners=False)`` would put it, as the depth metrics resize predictions to the ground
truth.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from fcndepth.errors import ShapeError
from fcndepth.eval.protocol import sample_bilinear
from fcndepth.io.kitti_text import ObjectLabel

ROAD_USERS = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram")
SOURCES = ("lidar", "box", "instance")


@dataclass(frozen=True)
class ObjectTruth:
    """One object's true distance and the pixels where depth maps are read for it.

    Attributes:
        kind: the label type (``Car``) or the instance's class name (``car``).
        object_id: the label's line index in its file, or the instance id.
        distance_m: the true distance (camera z, m).
        source: ``"lidar"``, ``"box"`` or ``"instance"`` (module docstring).
        u: pixel columns, at the truth's resolution.
        v: pixel rows.
        n_points: LiDAR points inside the box (``lidar``), else the number of pixels.

    Shape:
        u, v: (N,) int64, one entry per LiDAR point or pixel (a pixel may repeat where points share it).
    """

    kind: str
    object_id: int
    distance_m: float
    source: str
    u: np.ndarray
    v: np.ndarray
    n_points: int


def is_road_user(label: ObjectLabel, classes: Collection[str] = ROAD_USERS, max_truncation: float = 0.5,
                 max_occlusion: int = 1) -> bool:
    """Return True for a label of a road user that is neither truncated by half or more nor largely occluded."""
    return label.type in classes and label.truncated < max_truncation and label.occluded <= max_occlusion


def points_in_box(points_rect: np.ndarray, label: ObjectLabel) -> np.ndarray:
    """Return the (N,) bool mask of points inside ``label``'s 3D box (the rule of the module docstring).

    Shape:
        points_rect: (N, 3) in the rectified camera-0 frame.

    Raises:
        ShapeError: if ``points_rect`` is not (N, 3).

    Example:
        >>> from fcndepth.io.kitti_text import ObjectLabel
        >>> car = ObjectLabel("Car", 0.0, 0, 0.0, (0, 0, 1, 1), (1.5, 1.6, 4.0), (0.0, 1.6, 10.0), 0.0, None)
        >>> points_in_box(np.array([[1.9, 1.0, 10.0], [0.0, 1.0, 10.9], [0.0, 1.7, 10.0]]), car).tolist()
        [True, False, False]
    """
    points_rect = np.asarray(points_rect, dtype=np.float64)
    if points_rect.ndim != 2 or points_rect.shape[1] != 3:
        raise ShapeError(f"points_in_box: expected (N, 3) points in the rectified camera frame, got "
                         f"{points_rect.shape}")
    h, w, length = label.dimensions
    d = points_rect - np.asarray(label.location, dtype=np.float64)
    c, s = np.cos(label.rotation_y), np.sin(label.rotation_y)
    along = c * d[:, 0] - s * d[:, 2]  # the box's own axes: R_y(ry)^T d
    across = s * d[:, 0] + c * d[:, 2]
    return (np.abs(along) <= length / 2) & (np.abs(across) <= w / 2) & (d[:, 1] <= 0.0) & (d[:, 1] >= -h)


def nearest_face_z(label: ObjectLabel) -> float:
    """Return the camera z of the centre of the box's vertical face nearest the camera plane (m)."""
    _, w, length = label.dimensions
    c, s = np.cos(label.rotation_y), np.sin(label.rotation_y)
    return float(label.location[2] - max(abs(s) * length / 2, abs(c) * w / 2))


def box_core_pixels(bbox: Sequence[float], core: float, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(u, v)`` of the pixel centres in the central ``core`` share of a 2D box (left, top, right, bottom).

    Both are empty where that part of the box lies outside the (height, width) image.
    """
    left, top, right, bottom = (float(x) for x in bbox)
    cu, cv, hu, hv = (left + right) / 2, (top + bottom) / 2, (right - left) * core / 2, (bottom - top) * core / 2
    u = np.arange(max(0, int(np.ceil(cu - hu))), min(width - 1, int(np.floor(cu + hu))) + 1)
    v = np.arange(max(0, int(np.ceil(cv - hv))), min(height - 1, int(np.floor(cv + hv))) + 1)
    uu, vv = np.meshgrid(u, v)
    return uu.ravel().astype(np.int64), vv.ravel().astype(np.int64)


def lidar_object_truths(
    labels: Sequence[ObjectLabel],
    points_rect: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    image_hw: tuple[int, int],
    classes: Collection[str] = ROAD_USERS,
    max_truncation: float = 0.5,
    max_occlusion: int = 1,
    min_lidar_points: int = 5,
    box_core: float = 0.5,
    camera_z_offset_m: float = 0.0,
) -> list[ObjectTruth]:
    """Return the truth of every road user of a frame's labels, from the LiDAR points in its box or the box.

    Args:
        labels: the frame's labels (all of them; the filter keeps the road users).
        points_rect: the points in the rectified camera-0 frame.
        u: each point's pixel column in camera 2 (inside the image).
        v: each point's pixel row.
        z: each point's camera-2 z (m).
        image_hw: the frame's (height, width).
        classes: the label types that count.
        max_truncation: labels truncated this much or more are left out.
        max_occlusion: labels occluded more than this (0 visible, 1 partly, 2 largely, 3 unknown) are left out.
        min_lidar_points: fewer points inside the box fall back to the box.
        box_core: the share of the 2D box, in each direction, read for the fallback.
        camera_z_offset_m: camera 2's z minus the rectified frame's z (``P2[2, 3]``), added to box distances.

    Shape:
        points_rect: (N, 3); u, v, z: (N,).

    Raises:
        ShapeError: if the point arrays disagree in length.
    """
    points_rect = np.asarray(points_rect, dtype=np.float64).reshape(-1, 3)
    u, v, z = (np.asarray(a).reshape(-1) for a in (u, v, z))
    if not len(points_rect) == len(u) == len(v) == len(z):
        raise ShapeError(f"lidar_object_truths: points_rect, u, v, z must have one entry per point, got "
                         f"{len(points_rect)}, {len(u)}, {len(v)}, {len(z)}")
    out = []
    for index, label in enumerate(labels):
        if not is_road_user(label, classes, max_truncation, max_occlusion):
            continue
        inside = points_in_box(points_rect, label)
        n = int(inside.sum())
        if n >= min_lidar_points:
            out.append(ObjectTruth(label.type, index, float(np.median(z[inside])), "lidar", u[inside].astype(np.int64),
                                   v[inside].astype(np.int64), n))
            continue
        bu, bv = box_core_pixels(label.bbox, box_core, *image_hw)
        if bu.size:
            out.append(ObjectTruth(label.type, index, nearest_face_z(label) + camera_z_offset_m, "box", bu, bv, n))
    return out


def instance_object_truths(
    depth_m: np.ndarray,
    valid: np.ndarray,
    instance_id: np.ndarray,
    class_id: np.ndarray,
    class_names: Sequence[str],
    keep_classes: Collection[str],
    min_pixels: int = 10,
) -> list[ObjectTruth]:
    """Return the truth of every rendered object instance of a frame whose class is in ``keep_classes``.

    Args:
        depth_m: the true depth.
        valid: where it holds.
        instance_id: the instance ids (0 = none).
        class_id: the class ids.
        class_names: the name of each class id.
        keep_classes: the class names that count (an instance's class is the most frequent one of its pixels).
        min_pixels: instances with fewer valid pixels are left out.

    Shape:
        depth_m, valid, instance_id, class_id: (H, W).

    Raises:
        ShapeError: if the maps differ in shape or are not 2-D.
    """
    maps = [np.asarray(a) for a in (depth_m, valid, instance_id, class_id)]
    if maps[0].ndim != 2 or any(m.shape != maps[0].shape for m in maps):
        raise ShapeError(f"instance_object_truths: depth, valid, instance_id and class_id must be one (H, W) shape, "
                         f"got {[m.shape for m in maps]}")
    depth, ok, ids, cls = maps[0].astype(np.float64), maps[1].astype(bool), maps[2], maps[3]
    ok &= ids > 0
    v_all, u_all = np.nonzero(ok)
    ids_ok = ids[v_all, u_all]
    order = np.argsort(ids_ok, kind="stable")
    v_all, u_all, ids_ok = v_all[order], u_all[order], ids_ok[order]
    values, starts, counts = np.unique(ids_ok, return_index=True, return_counts=True)
    out = []
    for instance, start, count in zip(values, starts, counts):
        if count < min_pixels:
            continue
        vv, uu = v_all[start:start + count], u_all[start:start + count]
        kind = class_names[int(np.bincount(cls[vv, uu].astype(np.int64)).argmax())]
        if kind in keep_classes:
            out.append(ObjectTruth(kind, int(instance), float(np.median(depth[vv, uu])), "instance", uu, vv,
                                   int(count)))
    return out


def estimate_distance_m(pred_m: np.ndarray, truth: ObjectTruth, truth_hw: tuple[int, int],
                        max_depth_m: float | None = None) -> float:
    """Return the median of the predicted depth at the object's pixels, at most ``max_depth_m`` (module docstring).

    Shape:
        pred_m: (h, w), any resolution; ``truth_hw`` is the resolution of the object's pixels.

    Raises:
        ShapeError: if ``pred_m`` is not 2-D or the object has no pixel.
    """
    pred = np.asarray(pred_m, dtype=np.float64)
    if pred.ndim != 2:
        raise ShapeError(f"estimate_distance_m: expected an (H, W) prediction, got shape {pred.shape}")
    if truth.u.size == 0:
        raise ShapeError(f"estimate_distance_m: object {truth.kind} #{truth.object_id} has no pixel")
    if pred.shape == tuple(truth_hw):
        values = pred[truth.v, truth.u]
    else:
        values = sample_bilinear(pred[None, None], tuple(truth_hw), np.zeros_like(truth.v), truth.v, truth.u)
    median = float(np.median(values))
    return median if max_depth_m is None else min(median, float(max_depth_m))
