"""``task=predict ckpt=PATH``: run a trained model on a data source's split and write its depth maps.

Writes into the run folder (``fcndepth.tasks.output_dir``):

- ``depth/<frame>.png``: KITTI 16-bit depth (value / 256 m, 0 = invalid) at the resolution the model ran at;
- ``depth_color/<frame>.png``: the depth on a matplotlib colormap (near = warm), log scale by default;
- ``ground/<frame>.png`` (networks with ``model.vertical_world``): the ground mask, 8-bit, 255 × the probability
  that the pixel takes the prior (ground or sky, free space) and 0 where it stands upright (an obstacle);
- ``view/<frame>.png``: RGB beside the colour depth with the sector bars, and on labelled KITTI object frames the
  road users' boxes with true and estimated distance (:mod:`fcndepth.obstacle_view`);
- ``predict.mp4``: those views as a video at ``task.fps`` (:mod:`fcndepth.video`);
- ``predictions.csv``: per frame min / median / max depth, the nearest obstacle distance in the lower-central
  window (:class:`fcndepth.eval.obstacles.ObstacleRegion`) and per sector; ``objects.csv`` on labelled frames;
- ``preview.png``: RGB and depth side by side for the first frames (and the ground mask, for a vertical world),
  with the obstacle window and a colour bar;
- ``predict.json``: checkpoint, data, split, resolutions, flow, precision, settings, timing.

Nothing is written until every frame has been read and the output names are known to be distinct, and a folder
holding an earlier prediction is refused unless ``task.overwrite=true`` (:mod:`fcndepth.predict_outputs`).
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import Dataset

from fcndepth.checkpoint import build_flow_from_meta
from fcndepth.data.fit import FrameFit
from fcndepth.data.kitti_object import KittiObjectDataset
from fcndepth.depth_outputs import check_colormap, colour_bar, contact_sheet, depth_norm
from fcndepth.errors import CheckpointError, ConfigError, ShapeError
from fcndepth.eval.obstacles import ObstacleRegion
from fcndepth.eval.tables import to_csv, to_markdown
from fcndepth.eval_setup import evaluation_context
from fcndepth.evaluation import check_data_for_inputs, make_loader, obstacle_settings
from fcndepth.flow.base import check_source_for
from fcndepth.io.atomic import write_json_atomic, write_text_atomic
from fcndepth.io.png import write_rgb
from fcndepth.obstacle_truth import base_dataset, obstacle_truths
from fcndepth.predict_frames import OBJECT_COLUMNS, PredictContext, csv_columns, predict_frames
from fcndepth.predict_options import PredictOptions, video_fps
from fcndepth.predict_outputs import (
    VIDEO_NAME,
    check_frames,
    clear_outputs,
    output_stems,
    refuse_stale,
    stale_outputs,
)
from fcndepth.tasks import output_dir
from fcndepth.video import mp4_writer

log = logging.getLogger(__name__)

FLOW_FROM = ("auto", "checkpoint", "config")
RESOLUTION_MODES = ("checkpoint", "data", "error")
ITEM_KEYS = ("image_t", "image_prev", "K", "has_prev", "name")


def command_line_overrides() -> list[str]:
    """Return the task overrides of the running Hydra app (empty under the compose API)."""
    if not HydraConfig.initialized():
        return []
    return list(HydraConfig.get().overrides.task)


def flow_config(cfg: DictConfig, meta: dict[str, Any], flow_from: str, overrides: list[str]) -> tuple[DictConfig, str]:
    """Return ``(flow config, origin)``: the checkpoint's flow backend or ``cfg.flow``, as ``flow_from`` says.

    ``auto`` takes ``cfg.flow`` when ``overrides`` choose or change it (``flow=tvl1``, ``flow.preset=fast``) and
    the checkpoint's ``meta["flow"]`` otherwise; ``origin`` is ``"checkpoint"`` or ``"config"``.

    Raises:
        ConfigError: for an unknown ``flow_from``.
    """
    if flow_from not in FLOW_FROM:
        raise ConfigError(f"task.flow_from: expected one of {FLOW_FROM}, got {flow_from!r}")
    if flow_from == "auto":
        keys = [o.split("=", 1)[0].lstrip("+~") for o in overrides]
        flow_from = "config" if any(k == "flow" or k.startswith("flow.") for k in keys) else "checkpoint"
    if flow_from == "config":
        return cfg.flow, "config"
    return OmegaConf.create(dict(meta["flow"])), "checkpoint"


class ResizedDataset(Dataset):
    """Items of ``dataset`` with frames and K brought to (height, width) by :class:`fcndepth.data.fit.FrameFit`.

    Only the keys prediction needs are kept (``image_t``, ``image_prev``, ``K``, ``has_prev``, ``name``): ground
    truth at the old resolution would no longer match the frames.
    """

    def __init__(self, dataset: Dataset, height: int, width: int) -> None:
        self.dataset = dataset
        self.fitter = FrameFit(int(height), int(width), "resize")

    def __len__(self) -> int:
        return len(self.dataset)

    def _image(self, image: torch.Tensor, what: str) -> torch.Tensor:
        fitted = self.fitter.image(image.permute(1, 2, 0).numpy(), what)
        return torch.from_numpy(fitted.transpose(2, 0, 1).copy())

    def __getitem__(self, i: int) -> dict[str, Any]:
        item = self.dataset[i]
        h, w = item["image_t"].shape[-2:]
        out = {k: item[k] for k in ITEM_KEYS if k in item}
        out["image_t"] = self._image(item["image_t"], f"{item['name']} image_t")
        out["image_prev"] = self._image(item["image_prev"], f"{item['name']} image_prev")
        if "K" in item:
            out["K"] = torch.from_numpy(self.fitter.intrinsics(item["K"].double().numpy(), h, w).astype(np.float32))
        return out


class PredictionItems(Dataset):
    """Items of ``dataset`` with only the keys prediction reads (:data:`ITEM_KEYS`, and the exact flow for
    ``flow=gt``).

    Depth ground truth is dropped before batching: a source whose depth comes at each frame's own size (KITTI
    object frames of 1224x370 to 1242x375) would otherwise not stack into a batch.
    """

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> dict[str, Any]:
        item = self.dataset[i]
        return {k: item[k] for k in (*ITEM_KEYS, "flow_gt", "flow_valid") if k in item}


def fit_resolution(dataset: Dataset, data_hw: tuple[int, int], model_hw: tuple[int, int], mode: str,
                   ckpt: Path) -> tuple[Dataset, tuple[int, int]]:
    """Return ``(dataset, (H, W) the model runs at)`` after applying ``task.resolution`` to a resolution mismatch.

    Raises:
        ConfigError: for an unknown mode.
        ShapeError: in mode ``error`` when the data's resolution differs from the checkpoint's.
    """
    if mode not in RESOLUTION_MODES:
        raise ConfigError(f"task.resolution: expected one of {RESOLUTION_MODES}, got {mode!r}")
    if data_hw == model_hw or mode == "data":
        if data_hw != model_hw:
            log.warning("checkpoint %s was trained at %dx%d; predicting at the data's %dx%d (task.resolution=data)",
                        ckpt, *model_hw, *data_hw)
        return dataset, data_hw
    if mode == "error":
        raise ShapeError(f"checkpoint {ckpt} was trained at {model_hw[0]}x{model_hw[1]} but the data comes at "
                         f"{data_hw[0]}x{data_hw[1]}: set data.height={model_hw[0]} data.width={model_hw[1]}, or "
                         "task.resolution=checkpoint (resize) or task.resolution=data")
    return ResizedDataset(dataset, *model_hw), model_hw


def _flow_backend(cfg: DictConfig, meta: dict[str, Any], source: Any, dataset: Dataset, ckpt: Path,
                  resized: bool) -> tuple[Any, str]:
    if meta["inputs"] != "image+flow":
        return None, "none (image model)"
    node, origin = flow_config(cfg, meta, str(cfg.task.flow_from), command_line_overrides())
    if origin == "checkpoint":
        # The file's own dict, not the DictConfig: only a conf/flow class with checked arguments is built.
        backend = build_flow_from_meta(meta["flow"], ckpt)
    else:
        try:
            backend = instantiate(node)
        except Exception as exc:  # instantiate wraps any constructor error; say which config it came from
            raise CheckpointError(f"checkpoint {ckpt}: cannot build the flow backend {dict(node)} ({origin}): "
                                  f"{exc}") from exc
    hint = " (the checkpoint's flow; pass flow=dis to compute flow from the frames)" if origin == "checkpoint" else ""
    if backend.needs_batch and resized:
        raise ConfigError(f"flow {backend.name}{hint} reads the data's own flow, which cannot be resized to the "
                          "checkpoint's resolution; use a computed flow or task.resolution=data")
    try:
        check_source_for(backend, source.provides, source.describe())
    except ConfigError as exc:
        raise ConfigError(f"{exc}{hint}") from exc
    if not meta.get("single_frames", False):
        check_data_for_inputs(dataset, meta["inputs"], source.describe())
    return backend, f"{backend!r} from the {origin}"


def build_context(cfg: DictConfig, opts: PredictOptions) -> PredictContext:
    """Load the checkpoint, the data and its fit, the flow backend, colours and obstacle settings."""
    task = cfg.task
    # No source.prepare(): each source's dataset checks its own files (and renders a virtual city only where
    # auto_prepare says so). The flow backend is predict's own: the checkpoint's or cfg.flow (task.flow_from).
    ev = evaluation_context(cfg, Path(cfg.ckpt), split=task.split, precision=str(task.precision), flow="none",
                            prepare=False, max_frames=opts.max_frames)
    meta, source = ev.meta, ev.source
    data_hw, model_hw = (int(source.height), int(source.width)), (int(meta["height"]), int(meta["width"]))
    dataset, run_hw = fit_resolution(ev.dataset, data_hw, model_hw, str(task.resolution), ev.ckpt)
    dataset = PredictionItems(dataset)
    flow_backend, flow_text = _flow_backend(cfg, meta, source, dataset, ev.ckpt, run_hw != data_hw)
    max_m = opts.colour_max_depth_m or getattr(source, "max_depth_m", None) or meta["max_depth_m"]
    norm = depth_norm(opts.colour_min_depth_m, float(max_m), str(task.colour_scale))
    settings = obstacle_settings(cfg)
    truths = obstacle_truths(dataset, settings)
    base = base_dataset(dataset)
    # Only KITTI object frames give truth from what predict batches (K, names): the virtual city's needs its
    # class and instance maps, which prediction items leave out.
    kitti = isinstance(base, KittiObjectDataset) and truths is not None
    return PredictContext(
        **{**vars(ev), "dataset": dataset, "flow_backend": flow_backend}, data_hw=data_hw, run_hw=run_hw,
        flow_text=flow_text, norm=norm, cmap=check_colormap(str(task.colormap)),
        region=ObstacleRegion(**OmegaConf.to_container(task.obstacle, resolve=True)), settings=settings,
        truths=truths if kitti else None, label_index={s: i for i, s in enumerate(base.stems)} if kitti else {},
        fps=video_fps(opts.fps, source))


def run(cfg: DictConfig) -> dict[str, Any]:
    """Predict every frame of the split; return the summary of ``predict.json`` plus ``"rows"`` (the CSV rows).

    Raises:
        ConfigError: if no ``ckpt`` is given, for bad task options, or a run folder holding an earlier prediction
            without ``task.overwrite=true``.
        CheckpointError: for a missing or corrupt checkpoint, a model or flow backend it names that is not one of
            the project's classes (:func:`fcndepth.checkpoint.build_from_checkpoint_config`), or a flow backend
            that cannot be built.
        DataError: when the data cannot feed the model (no previous frames for a flow model, unreadable frames,
            two frames with one output name); nothing is written then.
        ShapeError: on a resolution mismatch with ``task.resolution=error``.
    """
    if cfg.ckpt is None:
        raise ConfigError("task=predict needs a checkpoint: python -m fcndepth task=predict ckpt=PATH "
                          "data=folder data.root=/path/to/frames")
    t0 = time.perf_counter()
    opts = PredictOptions.from_config(cfg.task)
    out = output_dir(cfg)
    stale = stale_outputs(out)
    refuse_stale(out, stale, opts.overwrite)
    ctx = build_context(cfg, opts)
    print(f"predicting {ctx.name} ({ctx.ckpt}) on {ctx.source.describe()}, split {ctx.split}, {len(ctx.dataset)} "
          f"frames at {ctx.run_hw[0]}x{ctx.run_hw[1]}, flow {ctx.flow_text}, {ctx.precision} on {ctx.device}")
    rows, objects, sheet, t_model = _predict(ctx, opts, out, stale)
    summary = _write_outputs(ctx, cfg, opts, out, rows, objects, sheet, t0, t_model)
    print(to_markdown(rows[:10], ["name", "min_depth_m", "median_depth_m", "max_depth_m", "nearest_obstacle_m"],
                      digits=2, caption=f"first {min(10, len(rows))} of {len(rows)} frames; all in "
                                        f"{out / 'predictions.csv'}"))
    print(f"predicted {len(rows)} frames in {summary['seconds']:.1f} s; outputs in {out}")
    return {**summary, "rows": rows}


def _predict(ctx: PredictContext, opts: PredictOptions, out: Path,
             stale: list[Path]) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[tuple], float]:
    """Read every frame first (names, truth), then clear ``stale`` and predict and write each frame's files.

    Returns ``(CSV rows, object rows, preview sheet, model seconds)`` (:func:`fcndepth.predict_frames.predict_frames`).
    """
    loader = make_loader(ctx.dataset, opts.batch_size, opts.num_workers)
    names, checked = check_frames(loader, ctx.truths, opts.progress)
    stems = output_stems(names)
    clear_outputs(stale)
    video = mp4_writer(out / VIDEO_NAME, ctx.fps) if opts.video else contextlib.nullcontext()
    with video as frames:
        return predict_frames(ctx, opts, checked or loader, stems, out, frames)


def _write_outputs(ctx: PredictContext, cfg: DictConfig, opts: PredictOptions, out: Path, rows: list[dict[str, Any]],
                   objects: list[dict[str, Any]], sheet: list[tuple], t0: float, t_model: float) -> dict[str, Any]:
    """Write ``predictions.csv``, ``objects.csv``, ``preview.png`` and ``predict.json``; return the summary (its
    ``seconds`` counted from ``t0``, the task's start, to ``predict.json``)."""
    write_text_atomic(out / "predictions.csv", to_csv(rows, csv_columns(rows)))
    if ctx.truths is not None:
        write_text_atomic(out / "objects.csv", to_csv(objects, OBJECT_COLUMNS))
    preview = None
    if sheet:
        preview = out / "preview.png"
        write_rgb(preview, contact_sheet(sheet, colour_bar(2 * sheet[0][0].shape[1], ctx.norm, ctx.cmap)))
    summary = _summary(ctx, cfg, opts, rows, objects, preview, time.perf_counter() - t0, t_model)
    write_json_atomic(out / "predict.json", summary)
    return summary


def _summary(ctx: PredictContext, cfg: DictConfig, opts: PredictOptions, rows: list[dict[str, Any]],
             objects: list[dict[str, Any]], preview: Path | None, seconds: float, t_model: float) -> dict[str, Any]:
    """Return what ``predict.json`` records."""
    return {
        "model": ctx.name, "checkpoint": str(ctx.ckpt), "model_inputs": ctx.meta["inputs"],
        "data": ctx.source.describe(), "split": ctx.split, "n_frames": len(rows), "data_resolution": list(ctx.data_hw),
        "model_resolution": [int(ctx.meta["height"]), int(ctx.meta["width"])], "predicted_at": list(ctx.run_hw),
        "resolution_mode": str(cfg.task.resolution), "flow": ctx.flow_text, "precision": f"{ctx.precision} on "
        f"{ctx.device}", "colormap": ctx.cmap, "colour_scale": str(cfg.task.colour_scale),
        "colour_range_m": [ctx.norm.vmin, ctx.norm.vmax], "obstacle": asdict(ctx.region),
        "obstacles": None if ctx.settings is None else asdict(ctx.settings),
        "obstacle_truth": None if ctx.truths is None else ctx.truths.describe(), "n_objects": len(objects),
        "predictions_csv": "predictions.csv", "objects_csv": "objects.csv" if ctx.truths is not None else None,
        "preview": None if preview is None else preview.name, "views": "view/" if opts.views else None,
        "video": VIDEO_NAME if opts.video else None, "fps": ctx.fps if opts.video else None, "seconds": seconds,
        "model_frames_per_s": len(rows) / t_model if t_model > 0 else None,
        # Frames without a previous frame went in as their own previous frame (zero motion).
        "frames_without_prev": [r["name"] for r in rows if not r["has_prev"]],
    }
