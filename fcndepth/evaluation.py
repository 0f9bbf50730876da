"""The evaluation loop shared by ``task=evaluate`` (and its real frames), training-time validation and the KITTI-C
side of ``task=bench_sweep``; the setup before it is :func:`fcndepth.eval_setup.evaluation_context`.

:func:`evaluate_model` iterates a loader once: moves the batch to the device, predicts with
:func:`fcndepth.inference.predict_depth` and updates a ``DepthEvaluator``. The robustness sweeps corrupt the frames
in their own loop (:func:`fcndepth.eval.sweep.run_sweep`), whose clean condition gives this loop's numbers. Reference
baselines (``median_depth``, ``ground_plane``) are built from their own ``conf/model`` yaml by :func:`reference_models`
so that every results table can show them beside the model. :class:`ObstaclePass` scores the same predictions'
obstacle measures (:mod:`fcndepth.eval.obstacles`) where the data has their truth.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset, Subset
from tqdm.auto import tqdm

from fcndepth.errors import DataError
from fcndepth.eval.obstacle_report import ObstacleEvaluator, ObstacleResults
from fcndepth.eval.obstacles import ObstacleSettings
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.inference import FlowBackend, predict_depth
from fcndepth.obstacle_truth import ObstacleTruths, obstacle_truths
from fcndepth.options import load

log = logging.getLogger(__name__)

BatchHook = Callable[[Mapping[str, Any], torch.Tensor, torch.Tensor, torch.Tensor], None]
REFERENCE_MODELS = ("median_depth", "ground_plane")
# Items checked for a previous frame before a flow model trains or is evaluated on a dataset.
CHECK_FRAMES = 8


def check_data_for_inputs(dataset: Dataset, inputs: str, description: str) -> None:
    """Raise DataError when a flow model meets image-only data (no frame of the first few has a previous one).

    Raises:
        DataError: naming the data and the model inputs.
    """
    if inputs != "image+flow":
        return
    n = min(len(dataset), CHECK_FRAMES)
    has_prev = []
    for i in range(n):
        item = dataset[i]
        has_prev.append("image_prev" in item and bool(item.get("has_prev", True)))
    if n and not any(has_prev):
        raise DataError(
            f"the model takes 'image+flow' but {description} has no previous frames (has_prev is False for the "
            f"first {n} items): image-only data cannot feed a flow model; use an image model (model=fcn_image)"
        )


def to_device(batch: Mapping[str, Any], device: torch.device) -> dict[str, Any]:
    """Return a copy of ``batch`` with every tensor moved to ``device`` (names and other values as they are)."""
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def evaluation_fields(flow_backend: Any) -> frozenset[str]:
    """Return the optional item parts an evaluation reads: the frames, and the exact flow where ``flow=gt``."""
    return frozenset({"frames", "flow"} if getattr(flow_backend, "needs_batch", False) else {"frames"})


class LoadOnly(Dataset):
    """``dataset`` whose items carry only ``fields`` of their optional parts (``VirtualCityDataset.load``).

    It reaches through ``Subset`` wrappers to a dataset with ``load(index, fields)``; the items of any other
    dataset come whole. An evaluation reads neither the class map nor, with computed flow, the exact flow,
    whose PNG decoding was about a third of a virtual-city item's 9.2 ms at 128x416.
    """

    def __init__(self, dataset: Dataset, fields: frozenset[str]) -> None:
        self.dataset, self.fields = dataset, frozenset(fields)

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> Any:
        base, i = self.dataset, index
        while isinstance(base, Subset):
            base, i = base.dataset, base.indices[i]
        load = getattr(base, "load", None)
        return load(i, self.fields) if callable(load) else self.dataset[index]


def make_loader(dataset: Dataset, batch_size: int, num_workers: int = 0) -> DataLoader:
    """Return a loader that visits ``dataset`` once, in order (for evaluation; the trainer has its own)."""
    if len(dataset) == 0:
        raise DataError("evaluation dataset is empty")
    return DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                      persistent_workers=False)


def evaluate_model(
    model: torch.nn.Module,
    loader: DataLoader,
    evaluator: Any,
    flow_backend: FlowBackend | None,
    flow_norm: FlowNormalization,
    device: torch.device,
    precision: str = "fp32",
    on_batch: BatchHook | None = None,
    desc: str = "evaluate",
    progress: bool = True,
) -> dict[str, float]:
    """Return ``evaluator.compute()`` after one pass of ``model`` over ``loader`` (the evaluator is reset first).

    Args:
        model: a depth model on ``device`` in eval mode (see :func:`fcndepth.inference.prepare_model`).
        loader: yields batches with ``image_t``, ``image_prev``, ``depth``, ``valid``, ``name`` (and ``K``).
        evaluator: a ``DepthEvaluator`` (``reset``, ``update(pred, gt, valid, names)``, ``compute``); it keeps
            the per-image records. Predictions go in at the model's resolution: the evaluator resizes them
            to the ground truth where the two differ (KITTI).
        flow_backend: the flow backend, or None for image-only models.
        flow_norm: the model's flow normalisation.
        device: where to run.
        precision: ``fp32`` or ``bf16``.
        on_batch: called as ``on_batch(batch, pred, image_t, image_prev)`` after each batch (figures, losses).
        desc: the progress bar's label.
        progress: show a tqdm bar.

    Raises:
        DataError: if the loader yields no batch or a batch without ground truth.
    """
    evaluator.reset()
    n_batches = 0
    for raw in tqdm(loader, desc=desc, disable=not progress, leave=False, dynamic_ncols=True):
        if "depth" not in raw or "valid" not in raw:
            raise DataError(f"{desc}: batches need 'depth' and 'valid' ground truth; got keys {sorted(raw)}")
        batch = to_device(raw, device)
        image_t, image_prev = batch["image_t"], batch["image_prev"]
        pred = predict_depth(model, image_t, image_prev, flow_backend, flow_norm, batch=batch, precision=precision)
        evaluator.update(pred, batch["depth"], batch["valid"], list(batch["name"]))
        if on_batch is not None:
            on_batch(batch, pred, image_t, image_prev)
        n_batches += 1
    if n_batches == 0:
        raise DataError(f"{desc}: the loader yielded no batch")
    return evaluator.compute()


@dataclass
class ExampleCollector:
    """Keeps ``count`` frames an evaluation sees (RGB, prediction, ground truth) for figures.

    Every ``stride``-th frame is kept (``stride = len(split) // count`` spreads them over the split), until
    ``count`` are kept. Use as ``on_batch`` of :func:`evaluate_model`; kept tensors are float32 on the CPU.
    """

    count: int = 4
    stride: int = 1
    examples: list[dict[str, Any]] = field(default_factory=list)
    seen: int = 0

    def __call__(self, batch: Mapping[str, Any], pred: torch.Tensor, image_t: torch.Tensor,
                 image_prev: torch.Tensor) -> None:
        """Add the frames of this batch that fall on the stride, until ``count`` are kept."""
        for i in range(pred.shape[0]):
            index, self.seen = self.seen, self.seen + 1
            if len(self.examples) >= self.count or index % max(1, self.stride):
                continue
            self.examples.append({
                "name": str(batch["name"][i]),
                "image": image_t[i].detach().float().cpu(),
                "pred": pred[i, 0].detach().float().cpu(),
                "depth": batch["depth"][i, 0].detach().float().cpu(),
                "valid": batch["valid"][i, 0].detach().cpu(),
            })


def evaluate_references(
    refs: Mapping[str, torch.nn.Module],
    loader: DataLoader,
    make_evaluator: Callable[[], Any],
    flow_norm: FlowNormalization,
    device: torch.device,
    desc: str = "evaluate",
    progress: bool = True,
    on_batch_for: Callable[[str], BatchHook | None] | None = None,
) -> tuple[dict[str, dict[str, float]], list[dict[str, Any]]]:
    """Return ``({name: metrics}, per-image records tagged with "model")`` of reference baselines on ``loader``.

    Each reference gets its own evaluator from ``make_evaluator()`` and runs in fp32 without flow (the
    baselines read neither); ``on_batch_for(name)`` gives its ``on_batch`` hook, if any (obstacle scores).
    """
    results: dict[str, dict[str, float]] = {}
    records: list[dict[str, Any]] = []
    for name, ref in refs.items():
        ev = make_evaluator()
        hook = on_batch_for(name) if on_batch_for is not None else None
        results[name] = evaluate_model(ref, loader, ev, None, flow_norm, device, "fp32", on_batch=hook,
                                       desc=f"{desc} {name}", progress=progress)
        records += [{"model": name, **r} for r in ev.records]
    return results, records


def model_config_by_name(cfg: DictConfig, name: str) -> DictConfig:
    """Return the resolved ``conf/model/<name>.yaml`` as it would compose into ``cfg`` (``model=<name>``).

    The yaml is placed at ``cfg.model`` of a copy of ``cfg`` before resolving, so interpolations such as
    ``${data.max_depth_m}`` take this run's values.

    Raises:
        ConfigError: if there is no such model yaml.
    """
    return load("model", name, cfg)


def fit_subset(dataset: Dataset, max_frames: int | None) -> Dataset:
    """Return ``dataset``, or evenly spaced ``max_frames`` of it (baselines fitted on a large training set)."""
    n = len(dataset)
    if max_frames is None or n <= max_frames:
        return dataset
    step = n / max_frames
    return Subset(dataset, [int(i * step) for i in range(max_frames)])


def reference_models(
    cfg: DictConfig,
    names: Sequence[str],
    fit_dataset: Dataset | None,
    device: torch.device,
    max_fit_frames: int | None = None,
) -> dict[str, torch.nn.Module]:
    """Return the reference baselines ``names`` built from their yaml, fitted where they need it, on ``device``.

    Args:
        cfg: the run config (for interpolations in the model yaml).
        names: model yaml names, e.g. :data:`REFERENCE_MODELS`.
        fit_dataset: the training split, for baselines with ``fit`` (``median_depth``); None skips those.
        device: where the models run.
        max_fit_frames: fit on at most this many evenly spaced training frames (None: all).

    Raises:
        ConfigError: for an unknown model name.
    """
    models: dict[str, torch.nn.Module] = {}
    for name in names:
        model = instantiate(model_config_by_name(cfg, name))
        if hasattr(model, "fit"):
            if fit_dataset is None:
                log.warning("reference %s needs a training split to fit on; the data has none, row skipped", name)
                continue
            model.fit(fit_subset(fit_dataset, max_fit_frames))
        models[name] = model.to(device).eval()
    return models


def obstacle_settings(cfg: DictConfig) -> ObstacleSettings | None:
    """Return the ``obstacles`` node of ``cfg`` built (``conf/obstacles/``), or None where it is left out."""
    node = OmegaConf.select(cfg, "obstacles")
    return instantiate(node) if node else None


@dataclass
class ObstacleHook:
    """An ``on_batch`` hook of :func:`evaluate_model` that scores every prediction's obstacles, then calls ``then``."""

    truths: ObstacleTruths
    evaluator: ObstacleEvaluator
    then: BatchHook | None = None

    def __call__(self, batch: Mapping[str, Any], pred: torch.Tensor, image_t: torch.Tensor,
                 image_prev: torch.Tensor) -> None:
        """Score each frame of the batch against its (cached) truth."""
        frames = self.truths(batch)
        for depth, truth in zip(pred[:, 0].detach().float().cpu().numpy(), frames, strict=True):
            self.evaluator.update(depth, truth)
        if self.then is not None:
            self.then(batch, pred, image_t, image_prev)


class ObstaclePass:
    """The obstacle measures of one evaluation pass (a split or the real frames): one evaluator per model.

    Args:
        truths: the pass's truth builder (:func:`fcndepth.obstacle_truth.obstacle_truths`).
        data: the data's one-line description, for the caption.
    """

    def __init__(self, truths: ObstacleTruths, data: str) -> None:
        self.truths = truths
        caption = (f"Table: obstacle measures on {data}; {truths.describe()}. Protocol: "
                   f"{truths.settings.describe()}.")
        self.results = ObstacleResults({}, caption)

    @classmethod
    def for_dataset(cls, dataset: Dataset, settings: ObstacleSettings | None, data: str) -> ObstaclePass | None:
        """Return the pass for ``dataset``, or None where the measures are off or the data lacks their truth."""
        truths = obstacle_truths(dataset, settings)
        return cls(truths, data) if truths is not None else None

    @property
    def fields(self) -> frozenset[str]:
        """Return the optional item parts the truth reads (add them to the loader's ``LoadOnly`` fields)."""
        return self.truths.fields

    def hook(self, name: str, then: BatchHook | None = None) -> ObstacleHook:
        """Return the ``on_batch`` hook that scores model ``name`` (a fresh evaluator), chaining ``then``."""
        evaluator = ObstacleEvaluator(self.truths.settings)
        self.results.evaluators[name] = evaluator
        return ObstacleHook(self.truths, evaluator, then)
