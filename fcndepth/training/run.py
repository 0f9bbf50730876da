"""Training from a composed config: build data, model, loss, flow, augmentation and trainer; train; summarise.

``task=train`` and ``task=train_eval`` call :func:`train_from_config`. Under ``torchrun`` every process
calls it; rank 0 prepares the data first (the others wait), and only rank 0 writes files.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fcndepth.checkpoint import config_hash, save_checkpoint
from fcndepth.device import resolve_device
from fcndepth.errors import ConfigError
from fcndepth.flow.base import check_source_for
from fcndepth.io.atomic import write_json_atomic
from fcndepth.options import chosen
from fcndepth.run_folder import output_dir
from fcndepth.training.distributed import DistInfo, barrier, init_distributed, process_device
from fcndepth.training.rng import seed_everything
from fcndepth.training.trainer import Trainer

log = logging.getLogger(__name__)


def run_meta(cfg: DictConfig, model: torch.nn.Module, source: Any) -> dict[str, Any]:
    """Return the checkpoint ``meta`` of a model trained under ``cfg`` on ``source``."""
    return {
        "inputs": model.inputs,
        "flow_input": instantiate(cfg.flow_input).to_dict(),
        "flow": OmegaConf.to_container(cfg.flow, resolve=True),
        "height": int(source.height),
        "width": int(source.width),
        "min_depth_m": float(model.min_depth_m),
        "max_depth_m": float(model.max_depth_m),
        "config_hash": config_hash(cfg),
        "model_name": chosen(cfg, "model"),
        "choices": OmegaConf.to_container(cfg.choices, resolve=True),
        "data": source.describe(),
        # A flow model trained on motionless pairs also predicts from a single frame (image_prev = image_t).
        "single_frames": model.inputs == "image" or float(OmegaConf.select(cfg, "trainer.static_pair_prob",
                                                                           default=0.0) or 0.0) > 0,
    }


def prepare_source(cfg: DictConfig, dist_info: DistInfo) -> Any:
    """Return the data source of ``cfg.data`` with its data ready (rank 0 prepares, the others wait)."""
    source = instantiate(cfg.data)
    if dist_info.is_main:
        folder = source.prepare()
        print(f"data: {source.describe()} in {folder}")
    barrier(dist_info)
    if not dist_info.is_main:
        source.prepare()
    return source


def car_camera_options(model: torch.nn.Module) -> list[str]:
    """Return the ``model.*`` options of ``model`` that assume a car camera above a level road (vertical world,
    road anchor)."""
    found = ["model.vertical_world"] if getattr(model, "vertical_world", False) else []
    cues = getattr(model, "cues", None)
    return found + (["model.road_anchor"] if getattr(cues, "road_anchor", False) else [])


def warn_car_camera_options(model: torch.nn.Module, cfg: DictConfig, dist_info: DistInfo) -> None:
    """Warn (log and print) when a car-camera option meets training data with drone flights."""
    options = car_camera_options(model)
    drones = float(OmegaConf.select(cfg, "data.drone_fraction", default=0.0) or 0.0)
    if options and drones > 0 and dist_info.is_main:
        msg = (f"warning: {' and '.join(options)} assume a car camera {model.cues.camera_height_m} m above a level "
               f"road, but data.drone_fraction={drones:g} trains on drone flights too, where that is wrong; "
               "set data.drone_fraction=0")
        log.warning(msg)
        print(msg)


def train_from_config(cfg: DictConfig) -> dict[str, Any]:
    """Train ``cfg.model`` on ``cfg.data``'s train split (validating on ``val``); return a summary dict.

    Models with ``trainable = False`` are fitted instead (``fit(train split)`` where they have it) and saved.

    Returns:
        ``{"checkpoint": best (or last) path, "last": ..., "best": ..., "objective": best monitored value,
        "epochs": ..., "steps": ..., "precision": ..., "seconds": ...}`` (paths are None on ranks > 0).

    Raises:
        ConfigError, DataError, CheckpointError: from the parts (bad options, image-only data for a flow
            model, a checkpoint to resume from that is missing or from another config).
    """
    t0 = time.perf_counter()
    device = resolve_device(cfg.device)
    dist_info = init_distributed(device)
    device = process_device(device, dist_info)
    seed_everything(int(cfg.seed))
    out = output_dir(cfg) if dist_info.is_main else Path(cfg.paths.output_dir)
    source = prepare_source(cfg, dist_info)
    if "train" not in source.splits:
        raise ConfigError(f"data: {source.describe()} has no 'train' split (splits: {list(source.splits)})")
    train_set = source.dataset("train")
    val_set = source.dataset("val") if "val" in source.splits else None
    seed_everything(int(cfg.seed))  # the same initial weights whatever the data source drew while preparing
    model = instantiate(cfg.model)
    warn_car_camera_options(model, cfg, dist_info)
    meta = run_meta(cfg, model, source)
    config = OmegaConf.to_container(cfg, resolve=True)
    model_config = OmegaConf.to_container(cfg.model, resolve=True)
    if not getattr(model, "trainable", True):
        return _fit_baseline(model, train_set, meta, model_config, config, out, dist_info, t0)
    flow_backend = None
    if model.inputs == "image+flow":
        flow_backend = instantiate(cfg.flow)
        check_source_for(flow_backend, source.provides, source.describe())
    trainer = Trainer(
        model=model,
        loss_fn=instantiate(cfg.loss),
        settings=instantiate(cfg.trainer),
        flow_backend=flow_backend,
        flow_norm=instantiate(cfg.flow_input),
        device=device,
        out_dir=out,
        meta=meta,
        model_config=model_config,
        config=config,
        augment=instantiate(cfg.augment),
        evaluator=instantiate(cfg.metrics),
        seed=int(cfg.seed),
        dist_info=dist_info,
    )
    result = trainer.fit(train_set, val_set, description=source.describe())
    summary = {
        "checkpoint": str(result.best_path or result.last_path) if dist_info.is_main else None,
        "last": str(result.last_path) if result.last_path else None,
        "best": str(result.best_path) if result.best_path else None,
        "objective": result.best_value,
        "monitor": trainer.best.get("key"),
        "best_epoch": trainer.best.get("epoch"),
        "epochs": result.epochs_done,
        "steps": result.steps_done,
        "precision": result.precision,
        "world_size": dist_info.world_size,
        "seconds": time.perf_counter() - t0,
        "history": str(out / "history.json"),
    }
    if dist_info.is_main:
        write_json_atomic(out / "train.json", summary)
    return summary


def _fit_baseline(model, train_set, meta, model_config, config, out: Path, dist_info: DistInfo,
                  t0: float) -> dict[str, Any]:
    if hasattr(model, "fit"):
        model.fit(train_set)
    summary: dict[str, Any] = {"checkpoint": None, "objective": None, "epochs": 0, "steps": 0,
                               "precision": "fp32", "world_size": dist_info.world_size}
    if dist_info.is_main:
        state = {"model": model.state_dict(), "model_config": model_config, "meta": meta, "epoch": 0, "step": 0,
                 "config": config, "history": {"steps": [], "epochs": []}}
        path = save_checkpoint(out / "checkpoints" / "last.pt", state)
        save_checkpoint(out / "checkpoints" / "best.pt", state)
        print(f"{meta['model_name']} is not trainable: fitted and saved {path}")
        summary.update(checkpoint=str(out / "checkpoints" / "best.pt"), last=str(path))
        summary["seconds"] = time.perf_counter() - t0
        write_json_atomic(out / "train.json", summary)
    return summary
