"""The setup every evaluation of a checkpoint shares: :func:`evaluation_context` returns one :class:`EvalContext`.

``task=evaluate``, ``task=sweep``, ``task=bench_sweep`` and ``task=predict`` each need the same things before
their loop: the device and precision, the checkpoint's model prepared for inference, the data source, its
split, the flow backend where the model reads flow, and a loader that decodes only what an evaluation reads.
Each task keeps its own parts (the sweep's baselines, predict's resizing and its checkpoint's flow).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset, Subset

from fcndepth.checkpoint import load_model
from fcndepth.device import choose_precision, resolve_device
from fcndepth.errors import CheckpointError, ConfigError
from fcndepth.evaluation import LoadOnly, check_data_for_inputs, evaluation_fields, make_loader
from fcndepth.flow.base import check_source_for
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.inference import FlowBackend, prepare_model

log = logging.getLogger(__name__)

# How evaluation_context builds the flow backend (see its docstring).
FLOW_MODES = ("model", "always", "none")
CheckModel = Callable[[dict[str, Any], Path], None]


@dataclass
class EvalContext:
    """What a loop over a checkpoint's predictions needs, built once by :func:`evaluation_context`."""

    ckpt: Path
    model: torch.nn.Module
    meta: dict[str, Any]
    name: str
    device: torch.device
    precision: str
    flow_norm: FlowNormalization
    source: Any
    folder: Path | None
    split: str
    dataset: Dataset
    flow_backend: FlowBackend | None

    @property
    def fields(self) -> frozenset[str]:
        """Return the optional item parts an evaluation reads: the frames, and the exact flow where ``flow=gt``."""
        return evaluation_fields(self.flow_backend)

    def items(self, fields: frozenset[str] | None = None) -> LoadOnly:
        """Return the dataset whose items carry only ``fields`` of their optional parts (default :attr:`fields`)."""
        return LoadOnly(self.dataset, self.fields if fields is None else fields)

    def loader(self, batch_size: int, num_workers: int = 0, extra: frozenset[str] = frozenset()) -> DataLoader:
        """Return the in-order loader of the items with :attr:`fields` plus ``extra`` (obstacle truth's maps).

        A source whose ground truth keeps each frame's own size (``frame_sized_truth``: KITTI object frames at
        ``gt_resolution=full``) is loaded one frame at a time whatever ``batch_size`` says, since such frames
        cannot be stacked; the metrics are per image either way.

        Raises:
            DataError: if the dataset is empty.
        """
        return make_loader(self.items(self.fields | extra), stackable_batch_size(self.source, batch_size),
                           num_workers)


def stackable_batch_size(source: Any, batch_size: int) -> int:
    """Return ``batch_size``, or 1 (logged) for a source whose ground truth keeps each frame's own size.

    Such frames (``frame_sized_truth``: KITTI object frames at ``gt_resolution=full``, 1224×370 to 1242×375)
    cannot be stacked into one batch; the metrics are per image either way.
    """
    if batch_size > 1 and bool(getattr(source, "frame_sized_truth", False)):
        log.info("%s: ground truth at each frame's own size, so frames are evaluated one at a time "
                 "(batch size 1 instead of %d)", source.describe(), batch_size)
        return 1
    return int(batch_size)


def resolve_split(source: Any, split: str | None) -> str:
    """Return the split to use: ``split`` if given, else ``"test"`` where present, else the source's only split.

    Raises:
        ConfigError: for a split the source lacks, or no split given for a source with several but no ``test``.
    """
    splits = tuple(source.splits)
    if split is not None:
        if split not in splits:
            raise ConfigError(f"task.split: {source.describe()} has no split {split!r}; splits: {list(splits)}")
        return str(split)
    if "test" in splits:
        return "test"
    if len(splits) == 1:
        return splits[0]
    raise ConfigError(f"task.split: {source.describe()} has several splits {list(splits)} and no 'test'; choose one")


def evaluation_context(
    cfg: DictConfig,
    ckpt: str | Path | Callable[[], Path],
    *,
    split: str | None,
    precision: str,
    flow: str = "model",
    prepare: bool = True,
    max_frames: int | None = None,
    check_model: CheckModel | None = None,
) -> EvalContext:
    """Return the context of an evaluation of ``ckpt`` on ``cfg.data``'s ``split``.

    In this order, so that what fails cheaply fails first and the checkpoint fails before any data is
    rendered: the device (``cfg.device``) and precision; the checkpoint's model, ``check_model(meta, path)``,
    :func:`fcndepth.inference.prepare_model`; the data source (prepared) and the split; the flow backend.

    Args:
        cfg: the run config (``device``, ``data``, ``flow``).
        ckpt: the checkpoint, or a function returning it, called once the device and precision are known (the
            sweep's cached default model, trained on first use, so that a bad option fails before the training).
        split: the split to evaluate; None for :func:`resolve_split`'s default.
        precision: ``auto``, ``bf16`` or ``fp32`` (:func:`fcndepth.device.choose_precision`).
        flow: ``"model"``: ``cfg.flow`` where the checkpoint's model reads flow (a source that cannot feed it is a
            CheckpointError naming the checkpoint, image-only data a DataError, another flow than the model was
            trained with a warning); ``"always"``: ``cfg.flow`` whatever the model (a sweep's rows share one
            flow; a source that cannot feed it is a ConfigError); ``"none"``: no backend (the caller builds it).
        prepare: call ``source.prepare()`` first (``False``: the source's ``dataset`` checks or prepares itself).
        max_frames: keep the first ``max_frames`` frames of the split (None: all).
        check_model: a task's own check of the loaded checkpoint (its ``meta`` and path), run before any data.

    Raises:
        ConfigError: for a bad device, precision, split or flow mode, or flow the data cannot feed (``"always"``).
        CheckpointError: for a missing or corrupt checkpoint, or flow the data cannot feed (``"model"``).
        DataError: for missing or unreadable data, and for image-only data given to a flow model (``"model"``).
    """
    if flow not in FLOW_MODES:
        raise ConfigError(f"evaluation_context: flow must be one of {FLOW_MODES}, got {flow!r}")
    device = resolve_device(cfg.device)
    precision = choose_precision(precision, device)
    path = Path(ckpt() if callable(ckpt) else ckpt)
    model, meta = load_model(path, device)
    if check_model is not None:
        check_model(meta, path)
    model = prepare_model(model, device, precision)
    name = str(meta["model_name"])
    source = instantiate(cfg.data)
    folder = source.prepare() if prepare else None
    split = resolve_split(source, split)
    dataset = source.dataset(split)
    if max_frames is not None and len(dataset) > max_frames:
        dataset = Subset(dataset, range(int(max_frames)))
    backend = _flow_backend(cfg, flow, meta, path, name, source, dataset)
    return EvalContext(ckpt=path, model=model, meta=meta, name=name, device=device, precision=precision,
                       flow_norm=FlowNormalization.from_dict(meta["flow_input"]), source=source, folder=folder,
                       split=split, dataset=dataset, flow_backend=backend)


def _flow_backend(cfg: DictConfig, flow: str, meta: dict[str, Any], ckpt: Path, name: str, source: Any,
                  dataset: Dataset) -> FlowBackend | None:
    """Return the flow backend of ``flow`` mode (see :func:`evaluation_context`), checked against the data."""
    if flow == "none" or (flow == "model" and meta["inputs"] != "image+flow"):
        return None
    backend = instantiate(cfg.flow)
    if flow == "always":
        check_source_for(backend, source.provides, source.describe())
        return backend
    try:
        check_source_for(backend, source.provides, source.describe())
    except ConfigError as exc:
        raise CheckpointError(f"checkpoint {ckpt} ({name}) cannot be evaluated on this data: {exc}") from exc
    # Outside the wrapping: this reads the first items, and a corrupt or wrong-size file among them is a
    # DataError naming it (as in predict and train), not a fault of the checkpoint (issue 16, item 9).
    check_data_for_inputs(dataset, meta["inputs"], source.describe())
    if meta["flow"].get("_target_") != OmegaConf.select(cfg, "flow._target_"):
        log.warning("checkpoint %s was trained with flow %s; evaluating with %s", ckpt,
                    meta["flow"].get("_target_"), cfg.flow.get("_target_"))
    return backend
