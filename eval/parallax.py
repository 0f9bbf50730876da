"""How much depth a flow field carries: forward-motion parallax, scored against the ground truth.

A camera that moves forward by ``s`` metres between two frames (no rotation) sees a static point at depth ``Z``
(in the current frame) move away from the principal point: it was at radius ``r_prev = r · Z / (Z + s)`` in the
previous frame, so the backward flow (on frame t's grid, pointing to where each pixel was in frame t-1, the
project's convention) has a radial component towards the principal point of ``f_r = r · s / (Z + s)`` and

    Z = s · (r / f_r − 1).

:func:`parallax_depth` is that formula with the exact forward motion; it needs no training and reads nothing of
the image, so its score on a split tells how much depth a flow backend delivers at the network's resolution
(the depth a flow network could learn from motion at best, with the speed known). ``python -m eval.parallax``
scores it on the car sequences of a virtual-city split for the exact flow and the computed backends, beside the
flat road (docs/training.md quotes the table).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable

import numpy as np
import torch

from eval.formulas import error_sums, metrics_from_sums
from fcndepth.errors import ShapeError
from fcndepth.models.camera import street_depth

# Pixels nearer the principal point than this (px), or with a radial flow below MIN_FLOW_PX, carry no usable
# parallax (the focus of expansion, and points too far to move).
MIN_RADIUS_PX = 20.0
MIN_FLOW_PX = 0.3


def parallax_depth(flow: np.ndarray, K: np.ndarray, forward_m: float, min_depth_m: float = 0.5,
                   max_depth_m: float = 80.0) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(depth, usable)``: the depth of forward-motion parallax per pixel (float64, H × W) and where it holds.

    Args:
        flow: (2, H, W) backward flow in pixels (u, v).
        K: (3, 3) intrinsics of the frame.
        forward_m: how far the camera moved forward between the frames (metres, > 0).
        min_depth_m: the depth is clipped to this below.
        max_depth_m: the depth is clipped to this above.

    ``usable`` is False near the principal point (:data:`MIN_RADIUS_PX`), where the radial flow is below
    :data:`MIN_FLOW_PX`, and where the formula gives a depth below ``min_depth_m``; ``depth`` is ``max_depth_m``
    there.

    Raises:
        ShapeError: if ``flow`` is not (2, H, W) or ``K`` not (3, 3).
        ValueError: if ``forward_m`` is not positive.
    """
    flow = np.asarray(flow, np.float64)
    K = np.asarray(K, np.float64)
    if flow.ndim != 3 or flow.shape[0] != 2:
        raise ShapeError(f"parallax_depth: flow must be (2, H, W), got {flow.shape}")
    if K.shape != (3, 3):
        raise ShapeError(f"parallax_depth: K must be (3, 3), got {K.shape}")
    if not forward_m > 0:
        raise ValueError(f"parallax_depth: forward_m must be > 0, got {forward_m}")
    h, w = flow.shape[1:]
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rx, ry = u - K[0, 2], v - K[1, 2]
    r = np.hypot(rx, ry)
    inward = -(flow[0] * rx + flow[1] * ry) / np.maximum(r, 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = forward_m * (r / inward - 1.0)
    usable = (r >= MIN_RADIUS_PX) & (inward >= MIN_FLOW_PX) & (z >= min_depth_m)
    return np.where(usable, np.clip(z, min_depth_m, max_depth_m), max_depth_m), usable


def delta1(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, max_depth_m: float = 80.0) -> float:
    """Return δ<1.25 of ``pred`` over the ``mask`` pixels of ``gt`` (H × W), the project's metric
    (:func:`eval.formulas.error_sums`: ground truth in (1e-3, ``max_depth_m``), no crop, no scaling; NaN for an
    empty mask)."""
    def t(a: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a))[None, None]

    sums = error_sums(t(np.asarray(pred, np.float64)), t(np.asarray(gt, np.float64)), t(np.asarray(mask, bool)),
                      1e-3, max_depth_m)
    return float(metrics_from_sums(sums)["delta1"][0])


def score_items(items: Iterable[dict], flows: dict[str, object], max_depth_m: float = 80.0) -> dict[str, float]:
    """Return the mean δ<1.25 over ``items`` of the flat road and of parallax from each of ``flows``.

    ``flows`` maps a name to a flow backend (called as ``backend(image_t, image_prev)`` on (1, 3, H, W) tensors)
    or to ``"gt"`` for the item's exact flow. Each item needs ``image_t``, ``image_prev``, ``depth``, ``valid``,
    ``K`` and ``T_prev_from_t`` (the forward motion is the norm of its translation). Pixels: valid ground truth
    within ``max_depth_m``; where parallax is not usable the flat road stands in (the ``+ road`` columns) or the
    pixel is left out (the ``usable`` share says how many remain).
    """
    sums: dict[str, list[float]] = {"flat road": []}
    for item in items:
        K = item["K"].numpy().astype(np.float64)
        gt = item["depth"][0].numpy().astype(np.float64)
        mask = item["valid"][0].numpy().astype(bool) & (gt > 1e-3) & (gt <= max_depth_m)
        # The flat road of the ground_plane baseline (1.65 m below a level camera, max_depth_m from the horizon up).
        road = street_depth(item["K"][None].float(), 1, *gt.shape, 1.65, max_depth_m, 0.0,
                            torch.device("cpu"))[0, 0].double().numpy()
        sums["flat road"].append(delta1(road, gt, mask, max_depth_m))
        forward = float(np.linalg.norm(item["T_prev_from_t"].numpy()[:3, 3]))
        if forward < 0.05:
            continue
        for name, backend in flows.items():
            if backend == "gt":
                flow = item["flow_gt"].numpy()
            else:
                flow = backend(item["image_t"][None], item["image_prev"][None])[0].numpy()
            depth, usable = parallax_depth(flow, K, forward, max_depth_m=max_depth_m)
            sums.setdefault(f"{name} + road", []).append(delta1(np.where(usable, depth, road), gt, mask, max_depth_m))
            sums.setdefault(f"{name} usable", []).append(delta1(depth, gt, mask & usable, max_depth_m))
            share = float((mask & usable).sum() / max(mask.sum(), 1))
            sums.setdefault(f"{name}: share of pixels usable", []).append(share)
    return {k: float(np.nanmean(v)) for k, v in sums.items() if v}


def main(argv: list[str] | None = None) -> None:
    """Print the table for the car sequences of a virtual-city split (the main job's set by default)."""
    from tqdm import tqdm

    from fcndepth.flow.dis import DISFlow
    from fcndepth.virtual_city.source import VirtualCitySource

    parser = argparse.ArgumentParser(prog="python -m eval.parallax", description=__doc__.split("\n")[0])
    parser.add_argument("--root", default="data/virtual_city", help="the virtual-city data folder")
    parser.add_argument("--train", type=int, default=50, help="training sequences of the set (its key)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--drone-fraction", type=float, default=0.0,
                        help="the set's share of drone sequences (its key; 0 as conf/data/virtual_city.yaml)")
    parser.add_argument("--presets", nargs="+", default=["ultrafast", "fast", "medium"], help="DIS presets")
    args = parser.parse_args(argv)
    source = VirtualCitySource(root=args.root, sequences={"train": args.train, "val": 2, "test": 4},
                               drone_fraction=args.drone_fraction)
    dataset = source.dataset(args.split)
    items = (dataset[i] for i in tqdm(range(len(dataset)), desc="parallax"))
    cars = [item for item in items if dataset.kind_of(item["name"]) == "car"]
    flows: dict[str, object] = {"exact flow": "gt", **{f"dis {p}": DISFlow(preset=p) for p in args.presets}}
    result = score_items(cars, flows)
    print(f"{source.describe()}, split {args.split}, {len(cars)} car frames, depth <= 80 m, no crop: mean δ<1.25")
    print("| predictor | mean δ<1.25 (or share) |\n|---|---|")
    for name, value in result.items():
        print(f"| {name} | {value:.3f} |")


if __name__ == "__main__":
    main()
