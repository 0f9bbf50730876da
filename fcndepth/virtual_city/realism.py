"""Realism measured, not claimed: the generated frames against real KITTI frames, as one table.

Statistics (each on both sides the same way):

- ``horizon_row``: row of the horizon at the centre column, as a fraction of the image height. KITTI: from
  a least-squares ground plane through the LiDAR points below the sensor; virtual city: from the camera
  pose (where a horizontal ray meets the centre column).
- ``mean_r/g/b``, ``std_r/g/b``: per-channel mean and standard deviation of the image in [0, 1].
- ``grad``: mean absolute horizontal + vertical intensity difference at 416 px width (texture / sharpness,
  what optical flow locks on to).
- ``sky``: share of sky pixels. Virtual city: the class map. KITTI (no labels): bright, smooth pixels
  connected to the top edge, a heuristic estimate.
- ``depth_*``: histogram of depth at the LiDAR points' pixels (KITTI) and of rendered depth at the same
  relative pixel positions (virtual city), in bins of metres, as shares of valid samples.
- ``row_*_m``: the per-row depth profile, the median of those same depth samples in bands of image rows
  (``row_60_70_m``: rows 60-70 % of the height down), where the flat-road geometry and the street's
  layout show: a street lined closer, or a camera tilted, moves the profile.

Only car sequences of the virtual city are compared (KITTI is a car camera); drone sequences are skipped.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage

from fcndepth.data.lidar import project_to_depth, read_velodyne_bin, velo_to_image_matrix
from fcndepth.errors import DataError
from fcndepth.io.kitti_text import calib_matrix, read_kitti_calib, read_poses
from fcndepth.io.png import read_depth_png, read_rgb, read_uint8_png
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.writer import frame_file

DEPTH_BINS_M = (0.0, 5.0, 10.0, 20.0, 40.0, 80.0, 200.0)
# Bands of relative image rows for the depth profile (KITTI's LiDAR reaches about 40 % down from the top).
ROW_BANDS = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
GRAD_WIDTH = 416


def depth_bin_names() -> list[str]:
    """Return the column names of the depth histogram, e.g. ``depth_0_5``."""
    return [f"depth_{lo:g}_{hi:g}" for lo, hi in itertools.pairwise(DEPTH_BINS_M)]


def row_band_names() -> list[str]:
    """Return the column names of the per-row depth profile, e.g. ``row_40_50_m``."""
    return [f"row_{round(100 * lo)}_{round(100 * hi)}_m" for lo, hi in itertools.pairwise(ROW_BANDS)]


def row_profile(rel_rows: np.ndarray, depths: np.ndarray) -> dict[str, float]:
    """Return the median depth (m) of the samples in each band of :data:`ROW_BANDS` (NaN for an empty band).

    Example:
        >>> p = row_profile(np.array([0.45, 0.46, 0.95]), np.array([30.0, 10.0, 5.0]))
        >>> p["row_40_50_m"], p["row_90_100_m"]
        (20.0, 5.0)
    """
    out = {}
    for name, (lo, hi) in zip(row_band_names(), itertools.pairwise(ROW_BANDS)):
        band = depths[(rel_rows >= lo) & (rel_rows < hi)] if hi < 1.0 else depths[rel_rows >= lo]
        out[name] = float(np.median(band)) if band.size else float("nan")
    return out


def colour_stats(image: np.ndarray) -> dict[str, float]:
    """Return per-channel mean and std and the mean gradient (at 416 px width) of an (H, W, 3) image."""
    out = {}
    for c, name in enumerate("rgb"):
        out[f"mean_{name}"] = float(image[..., c].mean())
        out[f"std_{name}"] = float(image[..., c].std())
    h, w = image.shape[:2]
    small = np.asarray(Image.fromarray(np.uint8(np.clip(image, 0, 1) * 255)).resize(
        (GRAD_WIDTH, max(2, round(h * GRAD_WIDTH / w))), Image.BILINEAR), dtype=np.float32).mean(2) / 255
    out["grad"] = float(np.abs(np.diff(small, axis=1)).mean() + np.abs(np.diff(small, axis=0)).mean())
    return out


def estimate_sky(image: np.ndarray) -> np.ndarray:
    """Return an (H, W) bool estimate of sky: bright, smooth, not green, connected to the top edge."""
    grey = image.mean(2)
    gy, gx = np.gradient(ndimage.uniform_filter(grey, 3))
    smooth = np.hypot(gx, gy) < 0.03
    bright = (image.min(2) > 0.5) & (image[..., 2] >= image[..., 1] - 0.05)
    labels, _ = ndimage.label(bright & smooth)
    top = np.unique(labels[0][labels[0] > 0])
    return np.isin(labels, top)


def depth_histogram(depths: np.ndarray) -> dict[str, float]:
    """Return the shares of ``depths`` (metres) in each bin of :data:`DEPTH_BINS_M`."""
    counts, _ = np.histogram(depths, bins=DEPTH_BINS_M)
    total = max(1, counts.sum())
    return {name: float(c / total) for name, c in zip(depth_bin_names(), counts)}


def kitti_frame(folder: Path, frame_id: str) -> dict:
    """Return the image, LiDAR depth map, calibration and horizon of one KITTI object-benchmark frame."""
    image = read_rgb(folder / "image_2" / f"{frame_id}.png")
    calib_path = folder / "calib" / f"{frame_id}.txt"
    calib = read_kitti_calib(calib_path)
    P2 = calib_matrix(calib, "P2", (3, 4), str(calib_path))
    R0 = calib_matrix(calib, "R0_rect", (3, 3), str(calib_path))
    Tr = calib_matrix(calib, "Tr_velo_to_cam", (3, 4), str(calib_path))
    points = read_velodyne_bin(folder / "velodyne" / f"{frame_id}.bin")
    h, w = image.shape[:2]
    depth = project_to_depth(points, velo_to_image_matrix(P2, R0, Tr[:, :3], Tr[:, 3]), h, w)
    # Ground plane in rectified camera coordinates (y down) through points well below the sensor.
    cam = (points[:, :3].astype(np.float64) @ Tr[:, :3].T + Tr[:, 3]) @ R0.T
    ground = (points[:, 2] < -1.4) & (points[:, 0] > 4) & (points[:, 0] < 30) & (np.abs(points[:, 1]) < 6)
    if ground.sum() < 50:
        raise DataError(f"{folder / 'velodyne' / (frame_id + '.bin')}: too few ground points to fit a plane")
    A = np.stack([cam[ground, 0], cam[ground, 2], np.ones(int(ground.sum()))], 1)
    (_, b, _), *_ = np.linalg.lstsq(A, cam[ground, 1], rcond=None)
    # On the plane y = a x + b z + c, the direction (0, b, 1) stays parallel to it: the horizon at x = 0.
    horizon = (P2[1, 1] * b + P2[1, 2]) / h
    return {"image": image, "depth": depth, "horizon": horizon}


def kitti_stats(folder: str | Path) -> dict[str, float]:
    """Return the statistics of every frame in a KITTI object-benchmark folder (image_2, velodyne, calib)."""
    folder = Path(folder)
    ids = sorted(p.stem for p in (folder / "image_2").glob("*.png"))
    if not ids:
        raise DataError(f"no KITTI frames in {folder / 'image_2'} (expected image_2/*.png, velodyne, calib)")
    rows, depths, rel_pixels = [], [], []
    for frame_id in ids:
        f = kitti_frame(folder, frame_id)
        row = colour_stats(f["image"])
        row["horizon_row"] = f["horizon"]
        row["sky"] = float(estimate_sky(f["image"]).mean())
        rows.append(row)
        v, u = np.nonzero(f["depth"] > 0)
        depths.append(f["depth"][v, u])
        h, w = f["depth"].shape
        rel_pixels.append(np.stack([v / h, u / w], 1))
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out.update(depth_histogram(np.concatenate(depths)))
    out.update(row_profile(np.concatenate(rel_pixels)[:, 0], np.concatenate(depths)))
    out["frames"] = len(ids)
    out["_lidar_pixels"] = np.concatenate(rel_pixels)
    return out


def city_stats(folder: str | Path, split: str, lidar_pixels: np.ndarray, max_frames: int = 200,
               seed: int = 0) -> dict[str, float]:
    """Return the same statistics over the car sequences of a generated split.

    Args:
        folder: the dataset folder (``VirtualCitySource.prepare()``).
        split: the split to read.
        lidar_pixels: (N, 2) relative (row, column) positions of LiDAR samples, where depth is sampled.
        max_frames: read at most this many frames (evenly spread).
        seed: for subsampling the LiDAR positions.
    """
    folder = Path(folder)
    seqs = sorted((folder / split).iterdir()) if (folder / split).is_dir() else []
    cars = [d for d in seqs if json.loads((d / "meta.json").read_text())["trajectory"]["kind"] == "car"]
    if not cars:
        raise DataError(f"no car sequences in {folder / split}; realism compares car views with KITTI")
    frames = [(d, i) for d in cars for i in range(1, len(read_poses(d / "poses.txt")))]
    frames = frames[:: max(1, len(frames) // max_frames)][:max_frames]
    rng = np.random.default_rng(seed)
    rows, depths, rel_rows = [], [], []
    for d, i in frames:
        image = read_rgb(frame_file(d, "image", i))
        h, w = image.shape[:2]
        row = colour_stats(image)
        K = calib_matrix(read_kitti_calib(d / "calib.txt"), "K", (3, 3))
        R = read_poses(d / "poses.txt")[i][:3, :3]
        # Horizontal rays through the centre column: world z of R (0, y, 1) is zero.
        y = -R[2, 2] / R[2, 1] if abs(R[2, 1]) > 1e-9 else np.inf
        row["horizon_row"] = float((K[1, 1] * y + K[1, 2]) / h)
        row["sky"] = float((read_uint8_png(frame_file(d, "class", i)) == C.SKY).mean())
        rows.append(row)
        depth, valid = read_depth_png(frame_file(d, "depth", i))
        pick = lidar_pixels[rng.choice(len(lidar_pixels), min(len(lidar_pixels), 5000), replace=False)]
        vv = np.clip((pick[:, 0] * h).astype(int), 0, h - 1)
        uu = np.clip((pick[:, 1] * w).astype(int), 0, w - 1)
        ok = valid[vv, uu]
        depths.append(depth[vv[ok], uu[ok]])
        rel_rows.append(pick[ok, 0])
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out.update(depth_histogram(np.concatenate(depths)))
    out.update(row_profile(np.concatenate(rel_rows), np.concatenate(depths)))
    out["frames"] = len(frames)
    return out


def compare(kitti_folder: str | Path, city_folder: str | Path, split: str, max_frames: int = 200) -> list[dict]:
    """Return the comparison table rows: KITTI, virtual city, and their difference."""
    kitti = kitti_stats(kitti_folder)
    lidar = kitti.pop("_lidar_pixels")
    city = city_stats(city_folder, split, lidar, max_frames)
    keys = ["frames", "horizon_row", "sky", "mean_r", "mean_g", "mean_b", "std_r", "std_g", "std_b", "grad",
            *depth_bin_names(), *row_band_names()]
    diff = {k: city[k] - kitti[k] for k in keys if k != "frames"}
    return [{"source": "KITTI", **{k: kitti[k] for k in keys}},
            {"source": f"virtual city ({split}, car)", **{k: city[k] for k in keys}},
            {"source": "difference", **diff}]
