"""``task=sweep``: evaluate a checkpoint under every corruption × severity of ``task.corruptions``.

``python -m fcndepth +experiment=blur_sweep`` (or ``task=sweep ckpt=PATH``). Without a checkpoint the
default model of the composed config is trained once by the train task and cached under
``${paths.cache_dir}/default_models/<hash of the training config>``, so the command works on a fresh
clone and a second run reuses the weights. The model is loaded once, each batch is loaded once and every
condition applied to it (:func:`fcndepth.eval.sweep.run_sweep`); the outputs are listed in
:mod:`fcndepth.eval.sweep_report`. Where the data has obstacle truth (:mod:`fcndepth.obstacle_truth`) and the
``obstacles`` node is on, every row also carries the obstacle columns
(:func:`fcndepth.eval.obstacle_report.obstacle_columns`).
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from fcndepth.checkpoint import config_hash, load_model
from fcndepth.errors import CheckpointError, ConfigError
from fcndepth.eval.sweep import Condition, ParamSpec, SweepOutcome, SweptModel, parse_conditions, result_rows, run_sweep
from fcndepth.eval.sweep_report import LAYOUTS, scores_from_rows, write_sweep_outputs
from fcndepth.eval_setup import EvalContext, evaluation_context
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.io.atomic import file_lock, read_json, write_json_atomic
from fcndepth.options import chosen, load
from fcndepth.tasks import output_dir

if TYPE_CHECKING:
    from torch.utils.data import DataLoader

    from fcndepth.eval.obstacles import ObstacleSettings
    from fcndepth.eval.robustness import RobustnessScores
    from fcndepth.obstacle_truth import ObstacleTruths

log = logging.getLogger(__name__)


def train_config(cfg: DictConfig, folder: Path) -> DictConfig:
    """Return ``cfg`` with ``task`` replaced by ``conf/task/train.yaml`` and the output folder set to ``folder``."""
    task = load("task", "train")
    task.pop("defaults", None)
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    with open_dict(out):
        out.task = task
        out.ckpt = None
        out.paths.output_dir = str(folder)
        # An interrupted training of the cached default model continues where it stopped.
        out.trainer.resume = "auto"
    return out


def training_view(cfg: DictConfig) -> DictConfig:
    """Return ``cfg`` as its default model is trained: ``data`` replaced by ``task.train_data`` where that is set.

    An experiment that scores networks trained on the virtual city on other data (``paper_kitti``) sets
    ``task.train_data``, so its default models are the ones (same config hash, same cache folder) that a sweep
    on the virtual city trains.
    """
    train_data = OmegaConf.select(cfg, "task.train_data")
    if train_data is None:
        return cfg
    out = copy.deepcopy(cfg)
    with open_dict(out):
        out.data = train_data
    return out


def default_checkpoint(cfg: DictConfig) -> Path:
    """Return the cached default checkpoint of ``cfg``'s training config, training it first where there is none.

    The cache folder is ``${paths.cache_dir}/default_models/<config_hash(cfg)>``; ``done.json`` there
    marks a finished training, so an interrupted one is redone rather than used. The training config is
    :func:`training_view` of ``cfg``.
    """
    cfg = training_view(cfg)
    key = config_hash(cfg)
    # The hash covers the model's config, so the folder needs no model name (and any run that composes the
    # same training config, under the CLI or the compose API, finds the same weights).
    folder = Path(cfg.paths.cache_dir) / "default_models" / key
    marker = folder / "done.json"
    with file_lock(folder.parent / f".{folder.name}.lock"):
        if marker.is_file():
            ckpt = Path(read_json(marker)["checkpoint"])
            if ckpt.is_file():
                log.info("no ckpt given: using the cached default model %s (training-config hash %s)", ckpt, key)
                return ckpt
        log.warning("no ckpt given: training the default model once; it is cached in %s (keyed by the "
                    "training-config hash %s) and reused by later runs with the same training config", folder, key)
        print(f"no ckpt given: training the default model once, cached in {folder}")
        from fcndepth.tasks.train import run as train

        result = train(train_config(cfg, folder))
        ckpt = Path(result["checkpoint"])
        write_json_atomic(marker, {"checkpoint": str(ckpt), "config_hash": key, "model": chosen(cfg, "model")})
    return ckpt


def _flow_text(backend: Any) -> str:
    if getattr(backend, "needs_batch", False):
        return f"{backend.name} (ground truth, NOT corrupted)"
    if not getattr(backend, "reads_frames", True):
        return f"{backend.name} (the same under every corruption: no motion cue)"
    return f"{backend.name} (recomputed from the corrupted frames)"


def _baseline(cfg: DictConfig, name: str | None, references: dict[str, Any], device: Any, precision: str,
              flow_norm: FlowNormalization) -> SweptModel | None:
    """Return the CE baseline: a reference model (ground_plane) or a checkpoint (``task.baseline_ckpt``)."""
    if not name:
        return None
    ckpt = OmegaConf.select(cfg, "task.baseline_ckpt")
    if ckpt:
        from fcndepth.inference import prepare_model

        model, meta = load_model(ckpt, device)
        return SweptModel(name, "baseline", prepare_model(model, device, precision),
                          FlowNormalization.from_dict(meta["flow_input"]))
    if name not in references:
        raise ConfigError(f"task.baseline: {name!r} is neither a reference model of task.references "
                          f"({', '.join(references) or 'none'}) nor given a checkpoint by task.baseline_ckpt")
    return SweptModel(name, "baseline", references.pop(name), flow_norm, precision="fp32")


def check_swept_checkpoint(cfg: DictConfig, meta: dict[str, Any], ckpt: Path) -> None:
    """Raise CheckpointError for a checkpoint trained for another input kind than ``cfg.model``'s; warn where it
    was trained with another flow than the sweep uses (``check_model`` of the sweep's evaluation context)."""
    want = OmegaConf.select(cfg, "model.inputs")
    if want is not None and meta["inputs"] != want:
        raise CheckpointError(
            f"checkpoint {ckpt} was trained for inputs {meta['inputs']!r} but the config's model takes {want!r}: "
            f"choose the model variant it was trained as (model=...) or a checkpoint trained for {want!r}")
    if meta.get("flow", {}).get("_target_") not in (None, OmegaConf.select(cfg, "flow._target_")):
        log.warning("the model was trained with flow %s but the sweep uses %s", meta["flow"].get("_target_"),
                    cfg.flow._target_)


def swept_context(cfg: DictConfig) -> EvalContext:
    """Return the evaluation context of a sweep of ``cfg.ckpt`` (or the cached default model) on ``task.split``.

    The checkpoint is loaded and checked before any data is rendered, after the device and precision (so a bad
    option fails before the default model's training); the flow backend is ``cfg.flow`` whatever the model.

    Raises:
        CheckpointError: for a missing or corrupt checkpoint, or one trained for another input kind than
            ``cfg.model``'s.
        ConfigError: for an unknown split, or a flow backend the data cannot serve.
    """
    t = cfg.task
    return evaluation_context(cfg, lambda: Path(cfg.ckpt) if cfg.ckpt else default_checkpoint(cfg),
                              split=str(t.split), precision=t.precision, flow="always",
                              max_frames=t.get("max_frames"),
                              check_model=lambda meta, ckpt: check_swept_checkpoint(cfg, meta, ckpt))


def swept_model(cfg: DictConfig, ctx: EvalContext) -> SweptModel:
    """Return the model under test of a sweep's context, as the rows name it."""
    name = str(ctx.meta.get("model_name") or chosen(cfg, "model"))
    return SweptModel(name, "model", ctx.model, ctx.flow_norm)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the sweep; write the tables, figures and report; return the rows, scores and files.

    Raises:
        ConfigError: for an unknown corruption or layout, a severity outside 1-5, an unknown baseline, or a
            flow backend the data cannot serve.
        CheckpointError: for a missing or corrupt checkpoint, or one trained for another input kind.
    """
    t = cfg.task
    conditions, param = _check_options(cfg)
    ctx = swept_context(cfg)
    models, baseline = _swept_models(cfg, ctx, conditions)
    loader, truths, settings = _loader(cfg, ctx)
    log.info("sweep: %d frames of %s split %r × %d conditions, models %s, flow %s, %s on %s", len(ctx.dataset),
             ctx.source.describe(), ctx.split, len(conditions), [m.name for m in models], ctx.flow_backend,
             ctx.precision, ctx.device)
    outcome = run_sweep(models, conditions, loader, lambda: instantiate(cfg.metrics), ctx.flow_backend, ctx.device,
                        int(cfg.seed), ctx.precision, bool(t.progress), obstacle_truths=truths,
                        obstacle_settings=settings)
    rows, scores, files = _write_outputs(cfg, ctx, models, baseline, conditions, param, outcome, truths, settings)
    print(files["table"].read_text(encoding="utf-8"))
    print(f"report: {files['report']}")
    corrupted = [r["dee"] for r in rows if r["role"] == "model" and r["condition"] != "clean"]
    objective = sum(corrupted) / len(corrupted) if corrupted else rows[0]["dee"]
    return {"objective": objective, "rows": rows, "scores": scores.to_dict() if scores else None,
            "files": {k: str(v) for k, v in files.items()}}


def _check_options(cfg: DictConfig) -> tuple[list[Condition], ParamSpec | None]:
    """Return the parsed conditions after checking the options that fail in a second (layout, scored data)."""
    t = cfg.task
    conditions, param = parse_conditions(t.corruptions)
    if t.layout not in LAYOUTS:
        raise ConfigError(f"task.layout: expected one of {', '.join(LAYOUTS)}, got {t.layout!r}")
    if t.get("train_data") is not None:
        # Scored data other than the training data: its folder and files are checked first, so that a missing
        # one fails in a second rather than after the default model's training.
        instantiate(cfg.data).dataset(t.split)
    return conditions, param


def _swept_models(cfg: DictConfig, ctx: EvalContext,
                  conditions: list[Condition]) -> tuple[list[SweptModel], SweptModel | None]:
    """Return the rows' models (the model under test, the baseline, the references) and the baseline."""
    from fcndepth.evaluation import reference_models

    t = cfg.task
    swept = swept_model(cfg, ctx)
    name, source = swept.name, ctx.source
    models = [swept]
    # CE needs the baseline under every severity; without severity conditions it is one more reference row.
    scored = any(c.severity is not None for c in conditions)
    baseline_name = t.baseline if scored else None
    names = list(dict.fromkeys([*(t.references or []),
                                *([t.baseline] if t.baseline and not t.baseline_ckpt else [])]))
    train_set = source.dataset("train") if "train" in source.splits and names else None
    refs = reference_models(cfg, names, train_set, ctx.device, t.get("reference_fit_frames")) if names else {}
    baseline = _baseline(cfg, baseline_name, refs, ctx.device, ctx.precision, ctx.flow_norm)
    if baseline is not None and baseline.name == name:  # e.g. fcn_flow against an older fcn_flow checkpoint
        baseline.name = f"{name} (baseline)"
    if baseline is not None:
        models.append(baseline)
    # Reference rows in fp32, as task=evaluate computes them, so both tables show the same numbers.
    models += [SweptModel(n, "reference", m, ctx.flow_norm, clean_only=True, precision="fp32")
               for n, m in refs.items()]
    return models, baseline


def _loader(cfg: DictConfig, ctx: EvalContext) -> tuple[DataLoader, ObstacleTruths | None, ObstacleSettings | None]:
    """Return ``(loader, obstacle truths, obstacle settings)`` of the swept frames (None where not scored)."""
    from fcndepth.evaluation import obstacle_settings
    from fcndepth.obstacle_truth import obstacle_truths

    settings = obstacle_settings(cfg)
    truths = obstacle_truths(ctx.dataset, settings)
    # Only what the sweep reads: no class map, no exact flow unless flow=gt (the maps obstacles need).
    loader = ctx.loader(int(cfg.task.batch_size), int(cfg.task.num_workers),
                        truths.fields if truths is not None else frozenset())
    return loader, truths, settings


def _write_outputs(cfg: DictConfig, ctx: EvalContext, models: list[SweptModel], baseline: SweptModel | None,
                   conditions: list[Condition], param: ParamSpec | None, outcome: SweepOutcome,
                   truths: ObstacleTruths | None, settings: ObstacleSettings | None,
                   ) -> tuple[list[dict[str, Any]], RobustnessScores | None, dict[str, Path]]:
    """Write the sweep's tables, figures and report (:func:`fcndepth.eval.sweep_report.write_sweep_outputs`);
    return ``(rows, scores or None, files)``."""
    from fcndepth.eval.formulas import HIGHER_IS_BETTER, METRIC_NAMES
    from fcndepth.eval.obstacle_report import obstacle_columns

    t, flow_backend, meta = cfg.task, ctx.flow_backend, ctx.meta
    name, source, precision, device = models[0].name, ctx.source, ctx.precision, ctx.device
    rows = result_rows(outcome, models, conditions, METRIC_NAMES, param)
    flow_text = _flow_text(flow_backend)
    for r in rows:
        model_inputs = next(m.model.inputs for m in models if m.name == r["model"])
        r["flow"] = flow_text if model_inputs == "image+flow" else "none (image only)"
    scores = scores_from_rows(rows, baseline.name if baseline is not None else None)
    protocol = instantiate(cfg.metrics)
    caption = (f"Model {name} ({meta['inputs']}, checkpoint {ctx.ckpt}) on {source.describe()}, split {t.split!r}, "
               f"{outcome.n_frames} frames. Metrics: {protocol.describe()}. Flow: {flow_text}. Both frames of a "
               f"pair get the same corruption parameters, drawn from a torch.Generator seeded by seed {cfg.seed}, "
               f"the condition and the batch. Precision {precision} on {device}.")
    if any("blur" in (c.corruption or "") for c in conditions):
        caption += " Gaussian blur radius = standard deviation in px (Pillow's convention)."
    obstacle_cols = obstacle_columns(settings) if truths is not None else ()
    if truths is not None:
        caption += (f" Obstacles ({', '.join(obstacle_cols)}) against the clean frame's {truths.describe()}; "
                    f"{settings.describe()}.")
    records = [{"model": m_name, "condition": c_label, **rec}
               for (m_name, c_label), ev in outcome.evaluators.items() for rec in ev.records]
    columns = ["model", "role", "condition", "corruption", "severity", *([param.column] if param else []),
               *METRIC_NAMES, "dee", *obstacle_cols, "n_images", "flow"]
    obstacle_records = [{"model": m_name, "condition": c_label, **rec}
                        for (m_name, c_label), ev in outcome.obstacles.items() for rec in ev.object_records]
    info = {"experiment": t.get("experiment"),
            "model": {"name": name, "inputs": meta["inputs"], "ckpt": str(ctx.ckpt),
                      "config_hash": meta.get("config_hash")},
            "protocol": {"data": source.describe(), "split": t.split, "n_frames": outcome.n_frames,
                         "flow": flow_text, "flow_corrupted": not flow_backend.needs_batch,
                         "metrics": protocol.protocol(), "metrics_text": protocol.describe(),
                         "seed": int(cfg.seed), "precision": precision,
                         "device": str(device),
                         "obstacles": settings.describe() if truths is not None else None},
            "timing": {"frames": outcome.n_frames, "conditions": len(conditions), "seconds": outcome.seconds,
                       "flow_seconds": outcome.flow_seconds, "throughput": outcome.throughput}}
    files = write_sweep_outputs(output_dir(cfg), rows, records, columns, METRIC_NAMES, HIGHER_IS_BETTER, param,
                                scores, caption, info, str(t.layout), obstacle_cols, obstacle_records)
    return rows, scores, files
