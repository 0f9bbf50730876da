"""The real-frame table of a report: a checkpoint scored on real KITTI frames beside the flat-road prior.

Configured by the ``real`` group (``real=kitti_object``, ``conf/real/``): a data source with LiDAR ground
truth, its metrics protocol (Garg crop, 80 m cap) and reference rows. The model, flow backend and
precision are the ones the synthetic split was evaluated with; frames without a previous frame go in as their
own previous frame (zero motion), as the model will see a single frame in use. Where the frames carry labels
(``label_2``) the obstacle measures (``obstacles`` node, :mod:`fcndepth.eval.obstacles`) score the model and
the references on the labelled road users and on the LiDAR's sectors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fcndepth.eval.figures import qualitative_grid
from fcndepth.eval.obstacle_report import ObstacleResults
from fcndepth.eval.report import results_caption
from fcndepth.eval_setup import stackable_batch_size
from fcndepth.evaluation import (
    ExampleCollector,
    ObstaclePass,
    evaluate_model,
    evaluate_references,
    make_loader,
    obstacle_settings,
    reference_models,
)
from fcndepth.flow.normalize import FlowNormalization


@dataclass
class RealFrameResults:
    """What :func:`evaluate_real_frames` returns: the table's columns, its caption, the records, a figure and
    the obstacle scores (None where the frames lack what they need or ``~obstacles``)."""

    results: dict[str, dict[str, float]]
    caption: str
    records: list[dict[str, Any]] = field(default_factory=list)
    figure: Path | None = None
    facts: dict[str, Any] = field(default_factory=dict)
    obstacles: ObstacleResults | None = None


def real_config(cfg: DictConfig) -> DictConfig | None:
    """Return the ``real`` node of ``cfg``, or None where no real frames are configured."""
    node = OmegaConf.select(cfg, "real")
    return node if node else None


def evaluate_real_frames(
    cfg: DictConfig,
    model: torch.nn.Module,
    meta: dict[str, Any],
    flow_backend: Any,
    device: torch.device,
    precision: str,
    out: Path,
    progress: bool = True,
) -> RealFrameResults | None:
    """Return the model's and the references' metrics on the configured real frames (None: none configured).

    With ``real.skip_missing`` a missing folder is reported and skipped instead of raising.

    Raises:
        DataError: when the real-frame folder is missing (and ``skip_missing`` is false) or malformed.
    """
    real = real_config(cfg)
    if real is None:
        return None
    root = OmegaConf.select(real, "data.root")
    if bool(real.get("skip_missing", False)) and (root is None or not Path(str(root)).is_dir()):
        print(f"real frames: none at {root} (set real.data.root=FOLDER for the real-frame table); skipped")
        return None
    source = instantiate(real.data)
    source.prepare()
    dataset = source.dataset("test")
    loader = make_loader(dataset, stackable_batch_size(source, int(real.get("batch_size", 4))), 0)
    name = str(meta["model_name"])
    flow_norm = FlowNormalization.from_dict(meta["flow_input"])
    examples = ExampleCollector(int(real.get("num_examples", 4)), stride=max(1, len(dataset) // 4))
    with_prev: list[bool] = []

    def on_batch(batch, pred, image_t, image_prev):
        examples(batch, pred, image_t, image_prev)
        with_prev.extend(bool(p) for p in batch["has_prev"])

    evaluator = instantiate(real.metrics)
    obstacles = _labelled_pass(dataset, obstacle_settings(cfg), source.describe())
    hook = obstacles.hook(name, on_batch) if obstacles is not None else on_batch
    results = {name: evaluate_model(model, loader, evaluator, flow_backend, flow_norm, device, precision,
                                    on_batch=hook, desc=f"real frames {name}", progress=progress)}
    records = [{"model": name, **r} for r in evaluator.records]
    refs = reference_models(cfg, [r for r in real.references if r != name], None, device)
    ref_results, ref_records = evaluate_references(refs, loader, lambda: instantiate(real.metrics), flow_norm,
                                                   device, desc="real frames", progress=progress,
                                                   on_batch_for=obstacles.hook if obstacles is not None else None)
    results.update(ref_results)
    records = [{**r, "split": "real"} for r in records + ref_records]
    facts = {"data": source.describe(), "split": "real frames", "n_images": evaluator.n_images,
             "flow": (f"{flow_backend!r}; {sum(with_prev)} of {len(with_prev)} frames with a previous frame, the "
                      "others as their own previous frame (zero motion)") if model.inputs == "image+flow" else None}
    caption = results_caption(evaluator.describe(), facts, list(refs))
    figure = None
    if examples.examples:
        figure = qualitative_grid(examples.examples, out / "figures" / "qualitative_real.png",
                                  max_depth_m=float(evaluator.settings.max_depth_m),
                                  min_depth_m=max(float(meta["min_depth_m"]), 0.5), title=f"{name}, real frames")
    return RealFrameResults(results, caption, records, figure, facts,
                            obstacles.results if obstacles is not None else None)


def _labelled_pass(dataset: Any, settings: Any, data: str) -> ObstaclePass | None:
    """Return the obstacle pass of the real frames where they carry labels (``label_2``), else None."""
    labels = getattr(dataset, "labels", None)
    if settings is None or labels is None or not any(labels(i) for i in range(len(dataset))):
        return None
    return ObstaclePass.for_dataset(dataset, settings, data)
