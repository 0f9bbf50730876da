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
from fcndepth.models.vertical import CONTACTS, check_contact, ground_target, road_depths, vertical_world_log_depth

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


def fit_road_tilt(depth: np.ndarray, valid: np.ndarray, K: np.ndarray, camera_height_m: float = 1.65,
                  near_m: float = 4.0, far_m: float = 30.0, half_width_m: float = 6.0) -> tuple[float, float]:
    """Return the tilt ``(a, b)`` of the road plane fitted to a LiDAR depth map (``a x + y + b z = h`` in camera
    coordinates, y down; the tilt of :func:`fcndepth.models.camera.tilted_road_depth`).

    The points ``near_m``-``far_m`` ahead, within ``half_width_m`` of the optical axis and within 0.35 m of the
    level road are fitted by least squares, three times, each time keeping the points within 8 cm of the last fit.

    Raises:
        ShapeError: if fewer than 50 points qualify.
    """
    depth, valid = np.asarray(depth, np.float64), np.asarray(valid, bool)
    v, u = np.nonzero(valid)
    z = depth[v, u]
    x, y = z * (u - K[0, 2]) / K[0, 0], z * (v - K[1, 2]) / K[1, 1]
    keep = (z > near_m) & (z < far_m) & (np.abs(x) < half_width_m) & (np.abs(y - camera_height_m) < 0.35)
    x, y, z = x[keep], y[keep], z[keep]
    if len(z) < 50:
        raise ShapeError(f"fit_road_tilt: {len(z)} road points {near_m:g}-{far_m:g} m ahead, expected at least 50")
    for _ in range(3):
        A = np.stack([np.ones_like(x), -x, -z], axis=1)
        coef = np.linalg.lstsq(A, y, rcond=None)[0]
        close = np.abs(y - A @ coef) < 0.08
        x, y, z = x[close], y[close], z[close]
    return float(coef[1]), float(coef[2])


def _log_roads(K: torch.Tensor, h: int, w: int, camera_height_m: float, far_m: float, contact: str,
               tilt: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Return the float64 log depth of the road (level, or tilted by ``tilt``) and, for ``contact="edge"``, of the
    road through the rows' top edges (:func:`fcndepth.models.vertical.road_depths`), else None."""
    check_contact(contact, "contact")
    road, top = road_depths(K, tilt, 1, h, w, camera_height_m, far_m, contact == "edge", torch.device("cpu"))
    return torch.log(road.double()), (None if top is None else torch.log(top.double()))


def vertical_world_depth(ground: np.ndarray, K: np.ndarray, camera_height_m: float = 1.65,
                         far_m: float = 80.0, contact: str = "centre") -> np.ndarray:
    """Return the (H, W) float64 depth of the vertical world for a known bool ground mask (``p`` 0 or 1), with
    upright pixels meeting the road at the ``contact`` of the first ground pixel below them."""
    h, w = ground.shape
    Kt = torch.from_numpy(np.asarray(K, np.float32))[None]
    log_road, log_contact = _log_roads(Kt, h, w, camera_height_m, far_m, contact)
    p = torch.from_numpy(np.asarray(ground, np.float64))[None, None]
    return vertical_world_log_depth(p, log_road, log_contact).exp()[0, 0].numpy()


def frame_metrics(pred: np.ndarray, depth: np.ndarray, valid: np.ndarray, crop: str = "garg",
                  max_depth_m: float = 80.0) -> dict[str, float]:
    """Return :data:`METRICS` of ``pred`` against the LiDAR truth under the KITTI protocol."""
    def t(a: np.ndarray, dtype) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype))[None, None]

    sums = error_sums(t(pred, np.float64), t(depth, np.float64), t(valid, bool), 1e-3, max_depth_m, crop)
    out = metrics_from_sums(sums)
    return {k: float(out[k][0]) for k in METRICS}


def score_frames(frames, thresholds=(0.2, 0.3, 0.5), camera_height_m: float = 1.65,
                 contact: str = "centre") -> dict[str, dict[str, float]]:
    """Return the mean :data:`METRICS` over ``frames`` (``(depth, valid, K)`` at the frame's resolution) of the flat
    road and of the vertical world with the LiDAR ground mask at each height threshold (and ``contact``)."""
    rows: dict[str, list[dict[str, float]]] = {}
    for depth, valid, K in frames:
        h, w = depth.shape
        Kt = torch.from_numpy(np.asarray(K, np.float32))[None]
        road = street_depth(Kt, 1, h, w, camera_height_m, 80.0, 0.0, torch.device("cpu"))[0, 0].double().numpy()
        rows.setdefault("flat road", []).append(frame_metrics(road, depth, valid))
        tilt = torch.tensor([fit_road_tilt(depth, valid, K, camera_height_m)])
        log_tilted, log_tilted_contact = _log_roads(Kt, h, w, camera_height_m, 80.0, contact, tilt)
        rows.setdefault("flat road tilted to the LiDAR's road plane", []).append(
            frame_metrics(log_tilted.exp()[0, 0].numpy(), depth, valid))
        for thr in thresholds:
            mask = lidar_ground_mask(depth, valid, K, camera_height_m, thr)
            pred = vertical_world_depth(mask, K, camera_height_m, contact=contact)
            rows.setdefault(f"vertical world, LiDAR ground < {thr:g} m", []).append(frame_metrics(pred, depth, valid))
            if thr == 0.3:
                on_tilt = vertical_world_log_depth(torch.from_numpy(mask.astype(np.float64))[None, None],
                                                   log_tilted, log_tilted_contact).exp()[0, 0].numpy()
                rows.setdefault("vertical world, LiDAR ground < 0.3 m, road tilted to the LiDAR's plane", []).append(
                    frame_metrics(on_tilt, depth, valid))
    return {name: {k: float(np.mean([r[k] for r in rs])) for k in METRICS} for name, rs in rows.items()}


def score_virtual_city(items, camera_height_m: float = 1.65, max_depth_m: float = 80.0,
                       contact: str = "centre") -> dict[str, dict[str, float]]:
    """Return the mean :data:`METRICS` over virtual-city items (``class_id``, ``K``, ``road_tilt``, depth truth) of
    the level road and of the road tilted by each item's ``road_tilt`` (the camera's true roll and pitch), alone and
    under the vertical world with the rendered ground mask (:func:`fcndepth.models.vertical.ground_target`) and
    ``contact``: what the representation can reach on the city, with and without knowing the camera's tilt (no
    crop)."""
    rows: dict[str, list[dict[str, float]]] = {}
    for item in items:
        h, w = item["depth"].shape[-2:]
        K = item["K"][None].float()
        p = ground_target(item["class_id"].view(1, 1, h, w)).double()
        roads = {"level road": _log_roads(K, h, w, camera_height_m, max_depth_m, contact),
                 "road tilted by the true pose": _log_roads(K, h, w, camera_height_m, max_depth_m, contact,
                                                            item["road_tilt"][None])}
        depth = item["depth"][0].double().numpy()
        valid = item["valid"][0].numpy() & (depth < max_depth_m)
        for name, (log_road, log_contact) in roads.items():
            world = vertical_world_log_depth(p, log_road, log_contact).exp()
            for label, pred in ((name, log_road.exp()), (f"vertical world, rendered mask, {name}", world)):
                rows.setdefault(label, []).append(frame_metrics(pred[0, 0].double().numpy(), depth, valid, "none",
                                                                max_depth_m))
    return {name: {k: float(np.mean([r[k] for r in rs])) for k in METRICS} for name, rs in rows.items()}


def _print_table(title: str, result: dict[str, dict[str, float]]) -> None:
    print(title)
    print("| predictor | δ<1.25 | abs_rel | RMSE (m) | si_log |\n|---|---|---|---|---|")
    for name, m in result.items():
        print(f"| {name} | {m['delta1']:.3f} | {m['abs_rel']:.3f} | {m['rmse']:.2f} | {m['si_log']:.3f} |")


def main(argv: list[str] | None = None) -> None:
    """Print the table for the frames of a KITTI object-layout folder, or for a virtual-city split."""
    from PIL import Image

    from fcndepth.data.kitti_object import KittiObjectSource, read_object_calibration

    parser = argparse.ArgumentParser(prog="python -m eval.vertical_oracle", description=__doc__.split("\n")[0])
    parser.add_argument("--root", default="../shared/data/kitti_object", help="a KITTI object-layout folder")
    parser.add_argument("--virtual-city", action="store_true",
                        help="score a virtual-city split instead (the main job's car set by default)")
    parser.add_argument("--city-root", default="data/virtual_city", help="the virtual-city data folder")
    parser.add_argument("--train", type=int, default=50, help="training sequences of the set (its key)")
    parser.add_argument("--residential-fraction", type=float, default=0.0, help="data.residential_fraction of the set")
    parser.add_argument("--split", default="test")
    parser.add_argument("--contact", choices=CONTACTS, default="centre",
                        help="where an upright pixel meets the road (model.vertical_contact)")
    args = parser.parse_args(argv)
    if args.virtual_city:
        from fcndepth.virtual_city.source import VirtualCitySource

        city = VirtualCitySource(root=args.city_root, sequences={"train": args.train, "val": 2, "test": 4},
                                 drone_fraction=0.0, residential_fraction=args.residential_fraction)
        dataset = city.dataset(args.split)
        _print_table(f"{city.describe()}, split {args.split}: depth <= 80 m, no crop, no scaling, mean over frames",
                     score_virtual_city((dataset[i] for i in range(len(dataset))), contact=args.contact))
        return
    source = KittiObjectSource(args.root)

    def frames():
        for stem in source.stems():
            paths = source.frame_paths(stem)
            with Image.open(paths["image"]) as image:  # the header alone gives the size
                w, h = image.size
            calib = read_object_calibration(paths["calib"], h, w)
            depth, valid = source.ground_truth(stem, calib)
            yield depth, valid & (depth < 80.0), calib.K

    _print_table(f"{source.describe()}: depth 1e-3-80 m, Garg crop, no scaling, mean over frames",
                 score_frames(frames(), contact=args.contact))


if __name__ == "__main__":
    main()
