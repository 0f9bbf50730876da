"""How much of a real frame's depth the vertical world holds, with the ground mask taken from the LiDAR.

The vertical world (:mod:`fcndepth.models.vertical`) needs one thing from a network: which pixels are ground.
This module gives it that mask from the truth instead, to bound what the representation can reach on real
frames before any network is trained. Each LiDAR pixel is ground when its point lies less than ``max_height_m``
above the flat road of the camera height (``height = camera_height_m − Y``, ``Y = z (v − c_y) / f_y`` the
point's downward camera coordinate); every other pixel takes the label of the nearest LiDAR pixel, and the rows
above the scan are not ground. The depth is then :func:`fcndepth.models.vertical.vertical_world_log_depth`
over the flat road of K and the camera height, as the network's head computes it, and is scored with the
project's KITTI protocol (:func:`eval.formulas.error_sums`: 1e-3-80 m, Garg crop, no scaling, mean over
frames), beside the flat road itself.

``python -m eval.vertical_oracle`` prints the table for a KITTI object-layout folder (the shared sample by
default; docs/models.md quotes it). It reads no image and trains nothing.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from scipy import ndimage

from eval.formulas import error_sums, metrics_from_sums
from fcndepth.errors import ShapeError
from fcndepth.models.camera import street_depth
from fcndepth.models.vertical import vertical_world_log_depth

METRICS = ("delta1", "abs_rel", "rmse", "si_log")


def lidar_ground_mask(depth: np.ndarray, valid: np.ndarray, K: np.ndarray, camera_height_m: float = 1.65,
                      max_height_m: float = 0.3) -> np.ndarray:
    """Return the dense (H, W) bool ground mask of a sparse LiDAR depth map (module docstring).

    Raises:
        ShapeError: if ``depth`` and ``valid`` differ in shape, are not 2-D, ``K`` is not (3, 3), or nothing is
            valid.
    """
    depth, valid, K = np.asarray(depth, np.float64), np.asarray(valid, bool), np.asarray(K, np.float64)
    if depth.ndim != 2 or depth.shape != valid.shape or K.shape != (3, 3):
        raise ShapeError(f"lidar_ground_mask: expected (H, W) depth and valid and a (3, 3) K, got {depth.shape}, "
                         f"{valid.shape}, {K.shape}")
    if not valid.any():
        raise ShapeError("lidar_ground_mask: the depth map has no valid pixel")
    rows = np.arange(depth.shape[0], dtype=np.float64)[:, None]
    y_down = depth * (rows - K[1, 2]) / K[1, 1]
    ground = valid & (camera_height_m - y_down < max_height_m)
    # Nearest valid pixel for every pixel: the indices of the closest True of `valid`.
    _, (iy, ix) = ndimage.distance_transform_edt(~valid, return_indices=True)
    mask = ground[iy, ix]
    mask[: int(np.flatnonzero(valid.any(axis=1))[0])] = False
    return mask


def vertical_world_depth(ground: np.ndarray, K: np.ndarray, camera_height_m: float = 1.65,
                         far_m: float = 80.0) -> np.ndarray:
    """Return the (H, W) float64 depth of the vertical world for a known bool ground mask (``p`` 0 or 1)."""
    h, w = ground.shape
    Kt = torch.from_numpy(np.asarray(K, np.float32))[None]
    road = street_depth(Kt, 1, h, w, camera_height_m, far_m, 0.0, torch.device("cpu")).double()
    p = torch.from_numpy(np.asarray(ground, np.float64))[None, None]
    return vertical_world_log_depth(p, torch.log(road)).exp()[0, 0].numpy()


def frame_metrics(pred: np.ndarray, depth: np.ndarray, valid: np.ndarray, crop: str = "garg",
                  max_depth_m: float = 80.0) -> dict[str, float]:
    """Return :data:`METRICS` of ``pred`` against the LiDAR truth under the KITTI protocol."""
    def t(a: np.ndarray, dtype) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype))[None, None]

    sums = error_sums(t(pred, np.float64), t(depth, np.float64), t(valid, bool), 1e-3, max_depth_m, crop)
    out = metrics_from_sums(sums)
    return {k: float(out[k][0]) for k in METRICS}


def score_frames(frames, thresholds=(0.2, 0.3, 0.5), camera_height_m: float = 1.65) -> dict[str, dict[str, float]]:
    """Return the mean :data:`METRICS` over ``frames`` (``(depth, valid, K)`` at the frame's resolution) of the flat
    road and of the vertical world with the LiDAR ground mask at each height threshold."""
    rows: dict[str, list[dict[str, float]]] = {}
    for depth, valid, K in frames:
        h, w = depth.shape
        road = street_depth(torch.from_numpy(np.asarray(K, np.float32))[None], 1, h, w, camera_height_m, 80.0, 0.0,
                            torch.device("cpu"))[0, 0].double().numpy()
        rows.setdefault("flat road", []).append(frame_metrics(road, depth, valid))
        for thr in thresholds:
            mask = lidar_ground_mask(depth, valid, K, camera_height_m, thr)
            pred = vertical_world_depth(mask, K, camera_height_m)
            rows.setdefault(f"vertical world, LiDAR ground < {thr:g} m", []).append(frame_metrics(pred, depth, valid))
    return {name: {k: float(np.mean([r[k] for r in rs])) for k in METRICS} for name, rs in rows.items()}


def main(argv: list[str] | None = None) -> None:
    """Print the table for the frames of a KITTI object-layout folder."""
    from PIL import Image

    from fcndepth.data.kitti_object import KittiObjectSource, read_object_calibration

    parser = argparse.ArgumentParser(prog="python -m eval.vertical_oracle", description=__doc__.split("\n")[0])
    parser.add_argument("--root", default="../shared/data/kitti_object", help="a KITTI object-layout folder")
    args = parser.parse_args(argv)
    source = KittiObjectSource(args.root)

    def frames():
        for stem in source.stems():
            paths = source.frame_paths(stem)
            with Image.open(paths["image"]) as image:  # the header alone gives the size
                w, h = image.size
            calib = read_object_calibration(paths["calib"], h, w)
            depth, valid = source.ground_truth(stem, calib)
            yield depth, valid & (depth < 80.0), calib.K

    result = score_frames(frames())
    print(f"{source.describe()}: depth 1e-3-80 m, Garg crop, no scaling, mean over frames")
    print("| predictor | δ<1.25 | abs_rel | RMSE (m) | si_log |\n|---|---|---|---|---|")
    for name, m in result.items():
        print(f"| {name} | {m['delta1']:.3f} | {m['abs_rel']:.3f} | {m['rmse']:.2f} | {m['si_log']:.3f} |")


if __name__ == "__main__":
    main()
