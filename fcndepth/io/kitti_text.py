"""KITTI text files: odometry ``poses.txt`` (one 3x4 row-major pose a line), ``key: numbers`` calibration, and
the object benchmark's ``label_2`` files (one object a line)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcndepth.errors import DataError, ShapeError
from fcndepth.io.atomic import write_text_atomic


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(values, dtype=np.float64).ravel())


def write_poses(path: str | os.PathLike, poses: np.ndarray) -> None:
    """Write (N, 4, 4) poses (T_world_cam) in KITTI odometry form: 12 numbers of [R|t] a line, atomically."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ShapeError(f"write_poses: expected (N, 4, 4) poses, got {poses.shape}")
    write_text_atomic(path, "".join(_fmt(p[:3, :4]) + "\n" for p in poses))


def read_poses(path: str | os.PathLike) -> np.ndarray:
    """Return the (N, 4, 4) float64 poses of a KITTI odometry ``poses.txt``.

    Raises:
        DataError: naming the file and line if it is missing or a line does not hold 12 numbers.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise DataError(f"missing poses file {path}") from exc
    poses = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            vals = np.array([float(v) for v in line.split()], dtype=np.float64)
        except ValueError as exc:
            raise DataError(f"{path}:{i}: not a list of numbers") from exc
        if vals.size != 12:
            raise DataError(f"{path}:{i}: expected 12 numbers of a 3x4 pose, got {vals.size}")
        pose = np.eye(4)
        pose[:3, :4] = vals.reshape(3, 4)
        poses.append(pose)
    return np.stack(poses) if poses else np.zeros((0, 4, 4))


def write_kitti_calib(path: str | os.PathLike, entries: dict[str, np.ndarray]) -> None:
    """Write ``name: numbers`` lines (row-major), as KITTI calibration files do, atomically."""
    write_text_atomic(path, "".join(f"{k}: {_fmt(v)}\n" for k, v in entries.items()))


def read_kitti_calib(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Return the numeric entries of a KITTI calibration file as flat float64 arrays, by key.

    Lines whose values are not numbers (``calib_time: 09-Jan-2012 13:57:47``) are skipped.

    Raises:
        DataError: naming the file if it is missing or holds no numeric entry.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise DataError(f"missing calibration file {path}") from exc
    out: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        key, sep, rest = line.partition(":")
        if not sep:
            continue
        try:
            out[key.strip()] = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            continue
    if not out:
        raise DataError(f"{path}: no numeric calibration entries found")
    return out


def calib_matrix(calib: dict[str, np.ndarray], key: str, shape: tuple[int, int], path: str = "") -> np.ndarray:
    """Return entry ``key`` of a parsed calibration reshaped to ``shape``, or raise DataError naming it."""
    where = f"{path}: " if path else ""
    if key not in calib:
        raise DataError(f"{where}calibration entry {key!r} missing (have {sorted(calib)})")
    vals = calib[key]
    if vals.size != shape[0] * shape[1]:
        raise DataError(f"{where}calibration entry {key!r} has {vals.size} numbers, expected {shape[0] * shape[1]}")
    return vals.reshape(shape)


OBJECT_LABEL_FIELDS = (
    "type",
    "truncated",
    "occluded",
    "alpha",
    "bbox_left",
    "bbox_top",
    "bbox_right",
    "bbox_bottom",
    "height",
    "width",
    "length",
    "x",
    "y",
    "z",
    "rotation_y",
    "score",
)


@dataclass(frozen=True)
class ObjectLabel:
    """One object of a KITTI object-benchmark label file (``label_2/NNNNNN.txt``), in camera 2's rectified frame.

    ``DontCare`` regions carry only a box; their other fields hold KITTI's placeholders (-1, -10, -1000).

    Attributes:
        type: ``Car``, ``Van``, ``Truck``, ``Pedestrian``, ``Person_sitting``, ``Cyclist``, ``Tram``, ``Misc``
            or ``DontCare``.
        truncated: fraction of the object outside the image, 0 (inside) to 1.
        occluded: 0 fully visible, 1 partly occluded, 2 largely occluded, 3 unknown.
        alpha: observation angle in radians, [-pi, pi].
        bbox: 2D box (left, top, right, bottom) in pixels of the image.
        dimensions: 3D size (height, width, length) in metres.
        location: bottom centre of the 3D box (x, y, z) in metres, camera coordinates.
        rotation_y: rotation about the camera's y axis in radians, [-pi, pi].
        score: detection confidence (only in result files, a 16th column), else None.
    """

    type: str
    truncated: float
    occluded: int
    alpha: float
    bbox: tuple[float, float, float, float]
    dimensions: tuple[float, float, float]
    location: tuple[float, float, float]
    rotation_y: float
    score: float | None = None


def _label_line(fields: list[str], where: str) -> ObjectLabel:
    if len(fields) not in (15, 16):
        raise DataError(f"{where}: expected 15 fields (16 with a score) of a KITTI object label, got {len(fields)}")
    values = []
    for name, text in zip(OBJECT_LABEL_FIELDS[1:], fields[1:]):
        try:
            values.append(float(text))
        except ValueError as exc:
            raise DataError(f"{where}: field {name!r} is not a number: {text!r}") from exc
    if not values[1].is_integer():
        raise DataError(f"{where}: field 'occluded' must be an integer, got {fields[2]!r}")
    return ObjectLabel(
        type=fields[0],
        truncated=values[0],
        occluded=int(values[1]),
        alpha=values[2],
        bbox=(values[3], values[4], values[5], values[6]),
        dimensions=(values[7], values[8], values[9]),
        location=(values[10], values[11], values[12]),
        rotation_y=values[13],
        score=values[14] if len(values) == 15 else None,
    )


def read_object_labels(path: str | os.PathLike) -> list[ObjectLabel]:
    """Return the objects of a KITTI object-benchmark label file, in file order (empty for an empty file).

    Raises:
        DataError: naming the file (and line and field) if it is missing, a line does not hold 15 or 16
            fields, a field is not a number, or ``occluded`` is not an integer.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise DataError(f"missing label file {path}") from exc
    return [_label_line(line.split(), f"{path}:{i}") for i, line in enumerate(lines, 1) if line.strip()]
