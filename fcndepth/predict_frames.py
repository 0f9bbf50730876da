"""The frame loop of ``task=predict``: per frame its depth PNG, colour depth, view, video frame and table rows.

:class:`PredictContext` is what the task builds once (model, data, flow, colours, obstacle settings and truth);
:func:`predict_frames` runs the model over the loader and writes each frame's files as it goes (the frames were
all checked before, :func:`fcndepth.predict_outputs.check_frames`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from fcndepth.depth_outputs import colorize_depth, colour_bar, depth_summary, outline_window
from fcndepth.eval.obstacles import ObstacleRegion, ObstacleSettings
from fcndepth.eval_setup import EvalContext
from fcndepth.evaluation import to_device
from fcndepth.inference import predict_depth
from fcndepth.io.kitti_text import ObjectLabel
from fcndepth.io.png import KITTI_DEPTH_MAX_M, write_depth_png, write_rgb, write_uint8_png
from fcndepth.models.vertical import ground_probability, recording_ground
from fcndepth.obstacle_truth import ObstacleTruths, base_dataset
from fcndepth.obstacle_view import PANEL_GAP_PX, FrameObstacles, compose_view, frame_obstacles, view_scale
from fcndepth.predict_options import PredictOptions

CSV_COLUMNS = ("index", "name", "has_prev", "min_depth_m", "median_depth_m", "max_depth_m", "nearest_obstacle_m",
               "obstacle_pixels", "ground_fraction", "depth_png", "color_png", "ground_png", "view_png")
OBJECT_COLUMNS = ("index", "name", "label_index", "kind", "truth_source", "true_distance_m", "estimated_distance_m",
                  "relative_error")


@dataclass
class PredictContext(EvalContext):
    """What the frame loop needs, built once by :func:`fcndepth.tasks.predict.build_context`: the evaluation
    context (its ``dataset`` the prediction items at the resolution the model runs at, its ``flow_backend`` the
    checkpoint's or the config's) and the outputs' settings."""

    data_hw: tuple[int, int]
    run_hw: tuple[int, int]
    flow_text: str
    norm: Any
    cmap: str
    region: ObstacleRegion
    settings: ObstacleSettings | None
    truths: ObstacleTruths | None
    label_index: dict[str, int]
    fps: float

    def dataset_labels(self, name: str) -> list[ObjectLabel]:
        """Return the labels of frame ``name`` (KITTI object frames; their line order is the truth's object ids)."""
        return base_dataset(self.dataset).labels(self.label_index[name])


def predict_frames(ctx: PredictContext, opts: PredictOptions, loader: Any, stems: list[str], out: Path,
                   video: Any) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[tuple], float]:
    """Predict and write every frame; return ``(CSV rows, object rows, preview sheet, model seconds)``."""
    rows: list[dict[str, Any]] = []
    objects: list[dict[str, Any]] = []
    sheet: list[tuple] = []
    scale = view_scale(ctx.run_hw[1], opts.view_scale)
    legend = colour_bar(2 * ctx.run_hw[1] * scale + PANEL_GAP_PX, ctx.norm, ctx.cmap)
    t_model = 0.0
    what = f"predict {ctx.name}" + (" + video" if video is not None else "")
    for raw in tqdm(loader, desc=what, disable=not opts.progress, dynamic_ncols=True):
        batch = to_device(raw, ctx.device)
        t1 = time.perf_counter()
        with recording_ground(ctx.model):
            pred = predict_depth(ctx.model, batch["image_t"], batch["image_prev"], ctx.flow_backend, ctx.flow_norm,
                                 batch=batch, precision=ctx.precision)
            ground = ground_probability(ctx.model)
        t_model += time.perf_counter() - t1
        depth_b = pred[:, 0].cpu().double().numpy()
        ground_b = ground[:, 0].cpu().numpy() if ground is not None else [None] * len(depth_b)
        images = raw["image_t"].permute(0, 2, 3, 1).numpy()
        Ks = raw["K"].double().numpy() if "K" in raw else [None] * len(depth_b)
        has_prev = raw["has_prev"].tolist() if "has_prev" in raw else [True] * len(depth_b)
        truths = ctx.truths(raw) if ctx.truths is not None else [None] * len(depth_b)
        for depth, image, K, name, prev, truth, free in zip(depth_b, images, Ks, raw["name"], has_prev, truths,
                                                            ground_b, strict=True):
            index, stem, name = len(rows), stems[len(rows)], str(name)
            shown = _obstacles(ctx, depth, K, truth, name)
            colour = colorize_depth(depth, ctx.norm, ctx.cmap)
            rgb = to_uint8(image)
            row = _write_frame(out, stem, name, index, bool(prev), depth, K, colour, ctx.region)
            if free is not None:
                row.update(_write_ground(out, stem, free))
            row.update(_sector_columns(shown))
            objects += [{"index": index, "name": name, "label_index": o.label_index, "kind": o.kind,
                         "truth_source": o.source, "true_distance_m": o.true_m, "estimated_distance_m": o.estimated_m,
                         "relative_error": (o.estimated_m - o.true_m) / o.true_m} for o in shown.objects] \
                if shown is not None else []
            if opts.views or video is not None:
                view = compose_view(rgb, colour, _view_caption(row, shown), scale, shown, ctx.settings, legend)
                if opts.views:
                    row["view_png"] = f"view/{stem}.png"
                    write_rgb(out / row["view_png"], view)
                if video is not None:
                    video.write(view)
            rows.append(row)
            if len(sheet) < opts.preview_frames:
                # A vertical-world network's ground mask as a third picture: white free space, black obstacles.
                mask = () if free is None else (np.repeat(to_uint8(free)[..., None], 3, axis=2),)
                sheet.append((rgb, outline_window(colour, ctx.region), *mask, _label(row)))
    return rows, objects, sheet, t_model


def _obstacles(ctx: PredictContext, depth: np.ndarray, K: np.ndarray | None, truth: Any,
               name: str) -> FrameObstacles | None:
    """Return what the view draws of the frame's obstacles; None where the measures are off or K is unknown."""
    if ctx.settings is None or (truth is None and K is None):
        return None
    labels = ctx.dataset_labels(name) if truth is not None else ()
    return frame_obstacles(depth, K, ctx.settings, truth, labels)


def _write_frame(out: Path, stem: str, frame_name: str, index: int, has_prev: bool, depth: np.ndarray,
                 K: np.ndarray | None, colour: np.ndarray, region: ObstacleRegion) -> dict[str, Any]:
    """Write one frame's depth PNG and colour picture; return its CSV row."""
    depth_png = Path("depth") / f"{stem}.png"
    color_png = Path("depth_color") / f"{stem}.png"
    # A KITTI PNG holds at most 255.996 m; models capped higher are clipped there (their CSV figures are not).
    write_depth_png(out / depth_png, np.minimum(depth, KITTI_DEPTH_MAX_M))
    write_rgb(out / color_png, colour)
    nearest, n_pixels = region.nearest_m(depth, K)
    return {"index": index, "name": frame_name, "has_prev": has_prev, **depth_summary(depth),
            "nearest_obstacle_m": nearest, "obstacle_pixels": n_pixels, "depth_png": depth_png.as_posix(),
            "color_png": color_png.as_posix()}


def to_uint8(values: np.ndarray) -> np.ndarray:
    """Return values in [0, 1] (an RGB frame, a ground probability map) as 8-bit levels: 255 × value, rounded."""
    return np.rint(np.clip(values, 0.0, 1.0) * 255.0).astype(np.uint8)


def _write_ground(out: Path, stem: str, free: np.ndarray) -> dict[str, Any]:
    """Write one frame's ground mask (255 × the probability of taking the prior); return its CSV columns."""
    ground_png = Path("ground") / f"{stem}.png"
    write_uint8_png(out / ground_png, to_uint8(free))
    return {"ground_fraction": float(np.mean(free > 0.5)), "ground_png": ground_png.as_posix()}


def _sector_columns(shown: FrameObstacles | None) -> dict[str, float]:
    """Return the CSV's per-sector nearest obstacles: ``sector_<k>_m`` predicted, ``lidar_sector_<k>_m`` true."""
    if shown is None:
        return {}
    columns = {f"sector_{k}_m": float(d) for k, d in enumerate(shown.predicted.nearest_m)}
    if shown.truth is not None:
        columns.update({f"lidar_sector_{k}_m": float(d) for k, d in enumerate(shown.truth.nearest_m)})
    return columns


def csv_columns(rows: list[dict[str, Any]]) -> list[str]:
    """Return the columns of predictions.csv: those of :data:`CSV_COLUMNS` the rows have, then the sectors'."""
    extra = [k for k in (rows[0] if rows else {}) if k.startswith(("sector_", "lidar_sector_"))]
    return [c for c in CSV_COLUMNS if not rows or c in rows[0]] + extra


def _label(row: dict[str, Any]) -> str:
    nearest = row["nearest_obstacle_m"]
    obstacle = "no obstacle" if math.isnan(nearest) else f"nearest obstacle {nearest:.1f} m"
    return f"{row['name']}: median {row['median_depth_m']:.1f} m, {obstacle}"


def _view_caption(row: dict[str, Any], shown: FrameObstacles | None) -> str:
    nearest = row["nearest_obstacle_m"]
    ahead = "no obstacle ahead" if math.isnan(nearest) else f"nearest obstacle ahead {nearest:.1f} m"
    boxes = "; boxes: true / estimated distance (* true from the box)" if shown is not None and shown.objects else ""
    return f"{row['name']}: {ahead} (central window), median depth {row['median_depth_m']:.1f} m{boxes}"
