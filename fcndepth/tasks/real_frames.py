"""The real-frame table of a report: a checkpoint scored on real KITTI frames beside the flat-road prior.

Configured by the ``real`` group (``real=kitti_object``, ``conf/real/``): a data source with LiDAR ground
truth, its metrics protocol (Garg crop, 80 m cap) and reference rows. The model, flow backend and
precision are the ones the synthetic split was evaluated with; frames without a previous frame go in as their
own previous frame (zero motion), as the model will see a single frame in use.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fcndepth.eval.figures import qualitative_grid
from fcndepth.eval.report import results_caption
from fcndepth.evaluation import ExampleCollector, evaluate_model, make_loader, reference_models
from fcndepth.flow.normalize import FlowNormalization

log = logging.getLogger(__name__)


@dataclass
class RealFrameResults:
    """What :func:`evaluate_real_frames` returns: the table's columns, its caption, the records and a figure."""

    results: dict[str, dict[str, float]]
    caption: str
    records: list[dict[str, Any]] = field(default_factory=list)
    figure: Path | None = None
    facts: dict[str, Any] = field(default_factory=dict)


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
    loader = make_loader(dataset, int(real.get("batch_size", 4)), 0)
    name = str(meta["model_name"])
    flow_norm = FlowNormalization.from_dict(meta["flow_input"])
    examples = ExampleCollector(int(real.get("num_examples", 4)), stride=max(1, len(dataset) // 4))
    evaluator = instantiate(real.metrics)
    results = {name: evaluate_model(model, loader, evaluator, flow_backend if model.inputs == "image+flow" else None,
                                    flow_norm, device, precision, on_batch=examples,
                                    desc=f"real frames {name}", progress=progress)}
    records = [{"model": name, "split": "real", **r} for r in evaluator.records]
    refs = reference_models(cfg, [r for r in real.references if r != name], None, device)
    for ref_name, ref in refs.items():
        ev = instantiate(real.metrics)
        results[ref_name] = evaluate_model(ref, loader, ev, None, flow_norm, device, "fp32",
                                           desc=f"real frames {ref_name}", progress=progress)
        records += [{"model": ref_name, "split": "real", **r} for r in ev.records]
    n_prev = sum(bool(dataset[i]["has_prev"]) for i in range(len(dataset)))
    facts = {"data": source.describe(), "split": "real frames", "n_images": evaluator.n_images,
             "flow": (f"{flow_backend!r}; {n_prev} of {len(dataset)} frames with a previous frame, the others "
                      "as their own previous frame (zero motion)") if model.inputs == "image+flow" else None}
    caption = results_caption(evaluator.describe(), facts, list(refs))
    figure = None
    if examples.examples:
        figure = qualitative_grid(examples.examples, out / "figures" / "qualitative_real.png",
                                  max_depth_m=float(evaluator.max_depth_m),
                                  min_depth_m=max(float(meta["min_depth_m"]), 0.5), title=f"{name}, real frames")
    return RealFrameResults(results, caption, records, figure, facts)
