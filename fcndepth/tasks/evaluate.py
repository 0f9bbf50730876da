"""``task=evaluate ckpt=PATH``: evaluate a checkpoint on a split, beside the reference baselines; write the report.

Writes into the run folder: ``metrics.json`` (every column's metrics, the protocol, the facts),
``records.csv`` (one row per image and model), ``results.{md,csv,tex,json}`` (the paper-style table),
``report.md`` and ``figures/qualitative.png`` (+ ``figures/training_curves.png`` where the checkpoint
holds a training history). Where the data has obstacle truth (the virtual city's classes and instances, KITTI
object frames' labels and LiDAR; :mod:`fcndepth.obstacle_truth`) also ``results_obstacles_{objects,sectors,
alarms}.*``, ``results_obstacles_records.csv`` and ``figures/obstacles.png``, and the same with
``results_real_obstacles_*`` and ``figures/obstacles_real.png`` for the real frames (docs/evaluation.md).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig

from fcndepth.checkpoint import load_checkpoint
from fcndepth.errors import CheckpointError, ConfigError
from fcndepth.eval.figures import qualitative_grid, training_curves
from fcndepth.eval.formulas import METRIC_NAMES
from fcndepth.eval.groups import group_means
from fcndepth.eval.report import write_report
from fcndepth.eval.tables import to_csv
from fcndepth.eval_setup import EvalContext, evaluation_context
from fcndepth.evaluation import (
    ExampleCollector,
    ObstaclePass,
    evaluate_model,
    evaluate_references,
    obstacle_settings,
    reference_models,
)
from fcndepth.io.atomic import write_json_atomic, write_text_atomic
from fcndepth.tasks import output_dir
from fcndepth.tasks.real_frames import RealFrameResults, evaluate_real_frames

log = logging.getLogger(__name__)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt``; return ``{"metrics": ..., "objective": delta1, ...}``.

    Raises:
        ConfigError: if no ``ckpt`` is given.
        CheckpointError: if the checkpoint is missing, corrupt or does not fit the data.
    """
    if cfg.ckpt is None:
        raise ConfigError("task=evaluate needs a checkpoint: python -m fcndepth task=evaluate ckpt=PATH")
    return evaluate_checkpoint(cfg, Path(cfg.ckpt), output_dir(cfg))


def evaluate_checkpoint(
    cfg: DictConfig, ckpt: Path, out: Path, training: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Evaluate checkpoint ``ckpt`` on ``cfg.data``'s ``cfg.task.split`` and write the outputs into ``out``.

    Args:
        cfg: the run config (``data``, ``flow``, ``metrics``, ``device``, ``task`` options).
        ckpt: the checkpoint.
        out: the run folder.
        training: the training summary to show in the report (``train_eval``), if any.

    Returns:
        ``{"metrics": {column: metrics}, "objective": the model's delta1, "report": path, ...}``.

    Raises:
        CheckpointError: for a missing or corrupt checkpoint, or one whose flow backend the data cannot feed.
        ConfigError: for an unknown split or options.
        DataError: naming the file for a missing, corrupt or wrong-size data file, and for image-only data given
            to a flow model.
    """
    t0 = time.perf_counter()
    ctx = _setup(cfg, ckpt)
    evaluation = _evaluate_split(cfg, ctx)
    real = evaluate_real_frames(cfg, ctx.model, ctx.meta, ctx.flow_backend, ctx.device, ctx.precision, out,
                                bool(cfg.task.progress))
    summary, report, obstacle_summaries = _write_outputs(cfg, ctx, evaluation, real, out, training, t0)
    _print_results(evaluation.results, real, obstacle_summaries, report)
    return {**summary, "report": str(report), "objective": evaluation.results[ctx.name]["delta1"]}


@dataclass
class SplitEvaluation:
    """What :func:`_evaluate_split` returns: the model's and the references' metrics on the split, their
    per-image records, the model's evaluator (its protocol and counts), the kept examples and obstacle scores."""

    results: dict[str, dict[str, float]]
    records: list[dict[str, Any]]
    evaluator: Any
    examples: ExampleCollector
    obstacles: ObstaclePass | None
    references: list[str]


def _setup(cfg: DictConfig, ckpt: Path) -> EvalContext:
    """Return the evaluation context of ``ckpt`` on ``task.split`` (warning where the resolutions differ)."""
    opts = cfg.task
    ctx = evaluation_context(cfg, ckpt, split=str(opts.split), precision=str(opts.precision), flow="model")
    meta, source = ctx.meta, ctx.source
    if (meta["height"], meta["width"]) != (source.height, source.width):
        log.warning("checkpoint %s was trained at %dx%d; the data comes at %dx%d", ckpt, meta["height"],
                    meta["width"], source.height, source.width)
    print(f"evaluating {ctx.name} ({ckpt}) on {source.describe()}, split {ctx.split}, {len(ctx.dataset)} frames, "
          f"{ctx.precision} on {ctx.device}")
    return ctx


def _evaluate_split(cfg: DictConfig, ctx: EvalContext) -> SplitEvaluation:
    """Return the model's and the reference baselines' results on the context's split."""
    opts, name = cfg.task, ctx.name
    obstacles = ObstaclePass.for_dataset(ctx.dataset, obstacle_settings(cfg), ctx.source.describe())
    # Only what the evaluation reads: no class map, no exact flow unless flow=gt (the maps obstacles need).
    loader = ctx.loader(int(opts.batch_size), int(opts.num_workers),
                        obstacles.fields if obstacles is not None else frozenset())
    evaluator = instantiate(cfg.metrics)
    n_examples = int(opts.num_examples)
    examples = ExampleCollector(n_examples, stride=max(1, len(ctx.dataset) // max(1, n_examples)))
    hook = obstacles.hook(name, examples) if obstacles is not None else examples
    results = {name: evaluate_model(ctx.model, loader, evaluator, ctx.flow_backend, ctx.flow_norm, ctx.device,
                                    ctx.precision, on_batch=hook, desc=f"evaluate {name}",
                                    progress=bool(opts.progress))}
    records = [{"model": name, **r} for r in evaluator.records]
    ref_names = [r for r in opts.references if r != name]
    fit_set = ctx.source.dataset("train") if "train" in ctx.source.splits else None
    refs = reference_models(cfg, ref_names, fit_set, ctx.device, opts.reference_fit_frames)
    ref_results, ref_records = evaluate_references(refs, loader, lambda: instantiate(cfg.metrics), ctx.flow_norm,
                                                   ctx.device, progress=bool(opts.progress),
                                                   on_batch_for=obstacles.hook if obstacles is not None else None)
    return SplitEvaluation({**results, **ref_results}, records + ref_records, evaluator, examples, obstacles,
                           list(refs))


def _write_outputs(cfg: DictConfig, ctx: EvalContext, evaluation: SplitEvaluation, real: RealFrameResults | None,
                   out: Path, training: dict[str, Any] | None,
                   t0: float) -> tuple[dict[str, Any], Path, list[tuple[str, dict[str, dict[str, float]]]]]:
    """Write the figures, obstacle tables, report, ``records.csv`` and ``metrics.json``.

    Returns ``(the metrics.json summary, the report's path, [(heading, obstacle summaries)] to print)``; the
    summary's ``seconds`` run from ``t0``, the evaluation's start.
    """
    name, meta, ckpt, evaluator = ctx.name, ctx.meta, ctx.ckpt, evaluation.evaluator
    results, records = evaluation.results, list(evaluation.records)
    facts = {
        "checkpoint": str(ckpt),
        "model": f"{name} (inputs {meta['inputs']}, {meta.get('epoch', 0)} epochs, config {meta['config_hash']})",
        "data": ctx.source.describe(),
        "data folder": str(ctx.folder),
        "split": ctx.split,
        "n_images": evaluator.n_images,
        "n_images_dbe": evaluator.n_boundary_images,
        "flow": repr(ctx.flow_backend) if ctx.flow_backend is not None else None,
        "precision": f"{ctx.precision} on {ctx.device}",
    }
    figures = _figures(out, evaluation.examples, meta, ckpt, name)
    by_kind = _by_kind(ctx.dataset, records, evaluator)
    extra = {}
    if by_kind:
        extra["by_kind"] = ("Car and drone sequences", by_kind, f"Table: the results above split by trajectory kind "
                                            f"(mean over each kind's images). Protocol: {evaluator.describe()}.")
    if real is not None:
        extra["real"] = ("Real frames", real.results, real.caption)
        records += real.records
        if real.figure is not None:
            figures["Qualitative results on real frames (RGB / prediction / LiDAR / error)"] = real.figure
    sections = []
    obstacles = evaluation.obstacles
    obstacle_passes = [("results_obstacles", "obstacles.png", "Obstacles", obstacles.results if obstacles else None),
                       ("results_real_obstacles", "obstacles_real.png", "Obstacles on real frames",
                        real.obstacles if real is not None else None)]
    obstacle_summaries = {}
    printed = []
    for stem, figure_name, heading, found in obstacle_passes:
        if found is not None:
            figure = out / "figures" / figure_name
            text, _ = found.write(out, stem, figure, title=f"{heading}: {name}")
            sections.append((heading, text))
            figures[f"{heading}: object distance and alarms"] = figure
            obstacle_summaries[stem] = found.summaries()
            printed.append((heading, obstacle_summaries[stem]))
    report = write_report(out, f"{name} on {ctx.source.describe()}", results, evaluator.describe(), facts,
                          evaluation.references, figures, training, extra_tables=extra, sections=sections)
    columns = ["model", "split", "name", "n_pixels", "n_edge_px", "scale", *METRIC_NAMES]
    write_text_atomic(out / "records.csv", to_csv([{"split": ctx.split, **r} for r in records], columns))
    summary = {"model": name, "checkpoint": str(ckpt), "split": ctx.split, "protocol": evaluator.protocol(),
               "metrics": results, "columns": list(results), "references": evaluation.references, "facts": facts,
               "seconds": time.perf_counter() - t0}
    if by_kind:
        summary["by_kind"] = by_kind
    if obstacles is not None:
        summary["obstacles"] = {"metrics": obstacle_summaries["results_obstacles"],
                                "caption": obstacles.results.caption}
    if real is not None:
        summary["real"] = {"metrics": real.results, "facts": real.facts, "caption": real.caption}
        if real.obstacles is not None:
            summary["real"]["obstacles"] = {"metrics": obstacle_summaries["results_real_obstacles"],
                                            "caption": real.obstacles.caption}
    write_json_atomic(out / "metrics.json", summary)
    return summary, report, printed


def _by_kind(dataset: Any, records: list[dict[str, Any]], evaluator: Any) -> dict[str, dict[str, float]]:
    """Return ``{"<model> (<kind>)": metrics}`` where the data knows each frame's trajectory kind (virtual city)
    and holds more than one kind; {} otherwise, or under pooled averaging (the records cannot give it)."""
    kind_of = getattr(dataset, "kind_of", None)
    if kind_of is None or getattr(evaluator, "averaging", "per_image") != "per_image":
        return {}
    out: dict[str, dict[str, float]] = {}
    models = list(dict.fromkeys(r["model"] for r in records))
    kinds = {kind_of(r["name"]) for r in records} - {None}
    if len(kinds) < 2:
        return {}
    for model in models:
        groups = group_means([r for r in records if r["model"] == model], kind_of, METRIC_NAMES)
        for kind in sorted(groups):
            out[f"{model} ({kind})"] = groups[kind]
    return out


def _figures(out: Path, examples: ExampleCollector, meta: dict[str, Any], ckpt: Path, name: str) -> dict[str, Path]:
    figures: dict[str, Path] = {}
    if examples.examples:
        figures["Qualitative results (RGB / prediction / ground truth / error)"] = qualitative_grid(
            examples.examples, out / "figures" / "qualitative.png", max_depth_m=float(meta["max_depth_m"]),
            min_depth_m=max(float(meta["min_depth_m"]), 0.5), title=name)
    history = _full_history(ckpt, meta)
    if history.get("steps"):
        figures["Training curves"] = training_curves(history, out / "figures" / "training_curves.png", title=name)
    return figures


def _full_history(ckpt: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """Return the training history for the curves: ``best.pt`` stops at its epoch, so prefer the ``last.pt``
    beside it when that one comes from the same training config."""
    history = load_checkpoint(ckpt).get("history") or {}
    last = ckpt.parent / "last.pt"
    if ckpt.name != "last.pt" and last.is_file():
        try:
            state = load_checkpoint(last)
        except CheckpointError:
            return history
        if state["meta"].get("config_hash") == meta["config_hash"]:
            history = state.get("history") or history
    return history


def _print_results(results: dict[str, dict[str, float]], real: RealFrameResults | None,
                   obstacles: list[tuple[str, dict[str, dict[str, float]]]], report: Path) -> None:
    """Print the obstacle summaries, the metric tables (split, then real frames) and the report's path."""
    for heading, summaries in obstacles:
        _print_obstacles(heading, summaries)
    _print_table(results)
    if real is not None:
        print("real frames:")
        _print_table(real.results)
    print(f"report: {report}")


def _print_obstacles(heading: str, summaries: dict[str, dict[str, float]]) -> None:
    keys = [k for k in ("object_n", "object_mean_rel_err", "object_within_25pct", "alarm_precision_10m",
                        "alarm_recall_10m") if k in next(iter(summaries.values()), {})]
    print(f"{heading.lower()}:")
    print(f"{'':<22}" + "".join(f"{k:>22}" for k in keys))
    for model, summary in summaries.items():
        print(f"{model:<22}" + "".join(f"{float(summary[k]):>22.4f}" for k in keys))


def _print_table(results: dict[str, dict[str, float]]) -> None:
    names = list(results)
    print("metric      " + "".join(f"{n:>16}" for n in names))
    for m in METRIC_NAMES:
        print(f"{m:<12}" + "".join(f"{results[n][m]:>16.4f}" for n in names))
