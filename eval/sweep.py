"""The corruption sweep: every condition (corruption × severity or parameter value) on every batch, loaded once.

A sweep is a list of :class:`Condition` (the clean frames first) parsed from ``task.corruptions``, and a
list of :class:`SweptModel` (the model under test, a CE baseline, reference rows). :func:`run_sweep` loads
each batch once, then for each condition corrupts both frames on the batch's device with one parameter set
(drawn from a ``torch.Generator`` seeded from the run seed, the condition and the batch index, so a rerun
gives the same numbers and a condition's parameters do not depend on which other conditions run), recomputes
flow from the corrupted frames once for all models that take flow, predicts and updates one
``DepthEvaluator`` per (model, condition), and, where the data has obstacle truth, one
:class:`~fcndepth.eval.obstacle_report.ObstacleEvaluator` per (model, condition) against the truth of the clean
frame (built once per batch), so a table can say whether blur 10 makes the car disappear. The clean frames
go through alone, as the evaluation loop sends them; the corrupted conditions of a batch are stacked into few
large forward passes.

``task.corruptions`` entries (YAML):

- ``paper_blur3``: one condition, the named preset (or a corruption at its default parameters);
- ``{name: fog, severities: [1, 2, 3, 4, 5]}``: one condition per severity level of the yaml;
- ``{name: all, severities: [1, 2, 3, 4, 5], exclude: [...]}``: the same for every corruption with levels;
- ``{name: gaussian_blur, param: radius_px, values: [1, 2, 3], column: blur_radius_px,
  label: "Gaussian blur radius (px)", clean_value: 0}``: one condition per explicit value; a value equal to
  ``clean_value`` is the clean frame itself (radius 0 = no blur), so that row is the clean row.
"""

from __future__ import annotations

import logging
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from omegaconf import DictConfig, ListConfig, OmegaConf
from torch.utils.data import DataLoader
from tqdm.auto import tqdm

from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.obstacle_report import ObstacleEvaluator, obstacle_columns
from fcndepth.eval.obstacles import FrameTruth, ObstacleSettings
from fcndepth.eval.robustness import check_severity, depth_estimation_error
from fcndepth.flow.normalize import FlowNormalization

log = logging.getLogger(__name__)

CLEAN = "clean"
ALL = "all"


@dataclass(frozen=True)
class Condition:
    """One evaluation condition: the clean frames, or a corruption at a severity or at explicit parameters.

    Attributes:
        label: the row's name in tables (``clean``, ``fog s3``, ``gaussian_blur radius_px=3``).
        corruption: the corruption's name in ``conf/corruption``, or None for the clean frames.
        severity: 1..5, or None.
        params: explicit parameters ``((name, value), ...)``, or empty.
        column: the table column that holds the swept parameter's value (``blur_radius_px``), or None.
    """

    label: str
    corruption: str | None = None
    severity: int | None = None
    params: tuple[tuple[str, float], ...] = ()
    column: str | None = None

    @property
    def value(self) -> float | None:
        """Return the swept parameter's value, or None."""
        return self.params[0][1] if self.params else None

    def build(self) -> Callable[..., tuple[torch.Tensor, torch.Tensor]] | None:
        """Return the pair corruption of this condition (None for the clean frames)."""
        if self.corruption is None:
            return None
        from fcndepth.augment.registry import build_corruption

        return build_corruption(self.corruption, severity=self.severity, **dict(self.params))

    def seed(self, base_seed: int, batch_index: int) -> int:
        """Return the generator seed of this condition on one batch (independent of the other conditions)."""
        return (int(base_seed) * 1_000_003 + zlib.crc32(self.label.encode("utf-8")) * 7919 + batch_index) % 2**63


@dataclass(frozen=True)
class ParamSpec:
    """The parameter a sweep varies explicitly (for the curves): its table column, axis label, clean value."""

    name: str
    column: str
    label: str
    clean_value: float | None

    def to_dict(self) -> dict[str, Any]:
        """Return the spec as plain data (stored in ``sweep.json`` for the aggregation)."""
        return {"name": self.name, "column": self.column, "label": self.label, "clean_value": self.clean_value}


def leveled_corruptions() -> list[str]:
    """Return the known corruptions that have severity levels (named presets such as ``paper_blur3`` have none)."""
    from fcndepth.augment.registry import corruption_spec, known_corruptions

    return [n for n in known_corruptions() if corruption_spec(n).get("severities") is not None]


def _plain(spec: Any) -> Any:
    return OmegaConf.to_container(spec, resolve=True) if isinstance(spec, (DictConfig, ListConfig)) else spec


def parse_conditions(spec: Sequence[Any], where: str = "task.corruptions") -> tuple[list[Condition], ParamSpec | None]:
    """Return the clean condition followed by every condition ``spec`` asks for, and the swept parameter.

    Raises:
        ConfigError: for an unknown corruption (the message lists the known ones), a severity outside 1-5,
            an entry that is neither a name nor a mapping with ``name``, unknown entry keys, a parameter entry
            without values, or two parameter entries with different columns.
    """
    from fcndepth.augment.registry import known_corruptions

    known = known_corruptions()
    conditions = [Condition(CLEAN)]
    param: ParamSpec | None = None
    for i, entry in enumerate(_plain(spec) or []):
        at = f"{where}[{i}]"
        if isinstance(entry, str):
            entry = {"name": entry}
        if not isinstance(entry, dict) or "name" not in entry:
            raise ConfigError(f"{at}: expected a corruption name or a mapping with 'name', got {entry!r}")
        unknown_keys = sorted(set(entry) - {"name", "severities", "exclude", "param", "values", "column", "label",
                                            "clean_value"})
        if unknown_keys:
            raise ConfigError(f"{at}: unknown keys {unknown_keys}; known: name, severities, exclude, param, values, "
                              "column, label, clean_value")
        name = str(entry["name"])
        if name == ALL:
            excluded = set(entry.get("exclude") or [])
            bad = sorted(excluded - set(known))
            if bad:
                raise ConfigError(f"{at}.exclude: unknown corruptions {bad}; known corruptions: {', '.join(known)}")
            names = [n for n in leveled_corruptions() if n not in excluded]
        else:
            if name not in known:
                raise ConfigError(f"{at}: unknown corruption {name!r}; known corruptions: {', '.join(known)}")
            names = [name]
        if "param" in entry:
            p = _param_spec(entry, at)
            if param is not None and param.column != p.column:
                raise ConfigError(f"{at}: one sweep varies one parameter for its curves; got columns "
                                  f"{param.column!r} and {p.column!r}")
            param = p
            for value in entry["values"]:
                v = float(value)
                if p.clean_value is not None and v == p.clean_value:
                    continue  # the clean row stands for it
                conditions.append(Condition(f"{name} {p.name}={v:g}", name, None, ((p.name, v),), p.column))
        elif "severities" in entry:
            severities = [check_severity(s, f"{at}.severities") for s in entry["severities"]]
            for n in names:
                conditions += [Condition(f"{n} s{s}", n, s) for s in severities]
        else:
            leveled = set(leveled_corruptions())
            for n in names:
                if n in leveled:
                    raise ConfigError(f"{at}: corruption {n!r} has severity levels; write "
                                      f"{{name: {n}, severities: [1, 2, 3, 4, 5]}} or give param and values")
            conditions += [Condition(n, n) for n in names]
    labels = [c.label for c in conditions]
    duplicates = sorted({x for x in labels if labels.count(x) > 1})
    if duplicates:
        raise ConfigError(f"{where}: conditions listed twice: {duplicates}")
    return conditions, param


def _param_spec(entry: Mapping[str, Any], at: str) -> ParamSpec:
    values = entry.get("values")
    if not values or not isinstance(values, (list, tuple)):
        raise ConfigError(f"{at}: parameter {entry['param']!r} needs a non-empty list 'values'")
    clean = entry.get("clean_value")
    name = str(entry["param"])
    return ParamSpec(name=name, column=str(entry.get("column") or name), label=str(entry.get("label") or name),
                     clean_value=float(clean) if clean is not None else None)


@dataclass
class SweptModel:
    """A model in the sweep and the conditions it is evaluated under.

    Attributes:
        name: its name in tables (``fcn_flow``, ``ground_plane``).
        role: ``model`` (under test), ``baseline`` (the CE denominator) or ``reference`` (clean rows only).
        model: the module, on the sweep's device, in eval mode.
        flow_norm: its flow normalisation.
        clean_only: evaluate only the clean condition (image-independent reference rows).
        precision: ``fp32`` or ``bf16`` for this model; None runs it at the sweep's precision.
    """

    name: str
    role: str
    model: torch.nn.Module
    flow_norm: FlowNormalization
    clean_only: bool = False
    precision: str | None = None


class _FlowOnce:
    """Wrap a flow backend so that the models of one condition share one flow computation."""

    def __init__(self, backend: Callable[..., torch.Tensor] | None) -> None:
        self.backend = backend
        # The frames themselves are kept (not their ids), so a freed tensor's reused id never matches.
        self._frames: tuple[torch.Tensor, torch.Tensor] | None = None
        self._flow: torch.Tensor | None = None
        self.seconds = 0.0

    def __call__(self, image_t: torch.Tensor, image_prev: torch.Tensor, batch: Any = None) -> torch.Tensor:
        same = self._frames is not None and self._frames[0] is image_t and self._frames[1] is image_prev
        if not same or self._flow is None:
            tic = time.perf_counter()
            self._flow = self.backend(image_t, image_prev, batch=batch)
            self.seconds += time.perf_counter() - tic
            self._frames = (image_t, image_prev)
        return self._flow


@dataclass
class SweepOutcome:
    """The evaluators of a sweep by (model name, condition label), the obstacle evaluators (where the data has
    obstacle truth) by the same keys, and how long it took."""

    evaluators: dict[tuple[str, str], Any] = field(default_factory=dict)
    obstacles: dict[tuple[str, str], ObstacleEvaluator] = field(default_factory=dict)
    n_frames: int = 0
    seconds: float = 0.0
    flow_seconds: float = 0.0
    evaluations: int = 0

    @property
    def throughput(self) -> float:
        """Return frames × conditions evaluated per second (every model, flow and corruption included)."""
        return self.evaluations / self.seconds if self.seconds > 0 else float("nan")


#: The batch keys that prediction reads besides the frames: K (ground_plane), the exact flow (flow=gt).
PREDICTION_KEYS = ("K", "flow_gt", "flow_valid")


def _repeat_batch(batch: Mapping[str, Any], times: int) -> Mapping[str, Any]:
    """Return the batch that goes with ``times`` stacked copies of its frames: :data:`PREDICTION_KEYS` repeated.

    Ground truth and the other keys stay out: the evaluators read them from the original batch.
    """
    if times == 1:
        return batch
    return {k: batch[k].repeat(times, *([1] * (batch[k].dim() - 1))) for k in PREDICTION_KEYS if k in batch}


def _counted(evaluator: Any, batch: Mapping[str, Any], gathered: dict[tuple[Any, ...], Any]) -> Any:
    """Return the batch's counted ground-truth pixels for ``evaluator``'s protocol, gathering them once."""
    key = evaluator.settings.counting
    if key not in gathered:
        gathered[key] = evaluator.count(batch["depth"], batch["valid"])
    return gathered[key]


def run_sweep(
    models: Sequence[SweptModel],
    conditions: Sequence[Condition],
    loader: DataLoader,
    make_evaluator: Callable[[], Any],
    flow_backend: Callable[..., torch.Tensor] | None,
    device: torch.device,
    seed: int,
    precision: str = "fp32",
    progress: bool = True,
    max_images_per_pass: int = 64,
    obstacle_truths: Callable[[Mapping[str, Any]], list[FrameTruth]] | None = None,
    obstacle_settings: ObstacleSettings | None = None,
) -> SweepOutcome:
    """Return the evaluators after one pass over ``loader`` with every condition applied to every batch.

    Args:
        models: the models to evaluate (each on ``device``, eval mode).
        conditions: the conditions, from :func:`parse_conditions`.
        loader: yields batches with ``image_t``, ``image_prev``, ``depth``, ``valid``, ``name`` (and ``K``).
        make_evaluator: returns a fresh ``DepthEvaluator`` (``instantiate(cfg.metrics)``).
        flow_backend: the configured flow backend (recomputed from the corrupted frames), or None.
        device: where corruption, flow input and models run.
        seed: the run seed; each (condition, batch) draws its corruption parameters from its own generator.
        precision: ``fp32`` or ``bf16`` (:func:`fcndepth.inference.predict_depth`).
        progress: show a tqdm bar.
        max_images_per_pass: corrupted conditions of a batch are stacked into forward passes of at most this
            many frames (a model runs faster on fewer, larger batches); 1 condition per pass at least.
        obstacle_truths: returns the obstacle truth of a batch's frames
            (:class:`fcndepth.obstacle_truth.ObstacleTruths`), or None: no obstacle scores.
        obstacle_settings: the obstacle settings (needed with ``obstacle_truths``).

    Raises:
        DataError: if the loader yields no batch, or a batch lacks ground truth.
    """
    from fcndepth.evaluation import to_device
    from fcndepth.inference import predict_depth

    names = [m.name for m in models]
    if len(set(names)) != len(names):
        raise ConfigError(f"sweep: models need distinct names for their rows, got {names}")
    if obstacle_truths is not None and obstacle_settings is None:
        raise ConfigError("sweep: obstacle_truths needs obstacle_settings")
    corruptions = {c.label: c.build() for c in conditions}
    outcome = SweepOutcome()
    for m in models:
        for c in conditions:
            if not (m.clean_only and c.corruption is not None):
                outcome.evaluators[(m.name, c.label)] = make_evaluator()
                if obstacle_truths is not None:
                    outcome.obstacles[(m.name, c.label)] = ObstacleEvaluator(obstacle_settings)
    flow = _FlowOnce(flow_backend) if flow_backend is not None else None
    tic = time.perf_counter()
    bar = tqdm(loader, desc=f"sweep ({len(conditions)} conditions)", disable=not progress, leave=False,
               dynamic_ncols=True)
    for b, raw in enumerate(bar):
        if "depth" not in raw or "valid" not in raw:
            raise DataError(f"sweep: batches need 'depth' and 'valid' ground truth; got keys {sorted(raw)}")
        batch = to_device(raw, device)
        frames = [str(n) for n in batch["name"]]
        n = len(frames)
        # The clean frames go through alone, exactly as the evaluation loop sends them (the clean row equals
        # task=evaluate); the corrupted conditions are stacked into few large forward passes.
        per_pass = max(1, int(max_images_per_pass) // n)
        # The batch's ground truth is gathered once per protocol and shared by every condition's evaluator.
        gathered: dict[tuple[Any, ...], Any] = {}
        truths = obstacle_truths(batch) if obstacle_truths is not None else None

        corrupted = [c for c in conditions if c.corruption is not None]
        groups = [[c for c in conditions if c.corruption is None]]
        groups += [corrupted[i:i + per_pass] for i in range(0, len(corrupted), per_pass)]
        for group in (g for g in groups if g):
            frames_t, frames_prev = [], []
            for cond in group:
                image_t, image_prev = batch["image_t"], batch["image_prev"]
                corruption = corruptions[cond.label]
                if corruption is not None:
                    # A CPU generator drives batches on any device, so CPU and CUDA runs draw the same parameters.
                    generator = torch.Generator().manual_seed(cond.seed(seed, b))
                    image_t, image_prev = corruption(image_t, image_prev, depth=batch["depth"], generator=generator)
                frames_t.append(image_t)
                frames_prev.append(image_prev)
            stacked = _repeat_batch(batch, len(group))
            image_t = frames_t[0] if len(group) == 1 else torch.cat(frames_t)
            image_prev = frames_prev[0] if len(group) == 1 else torch.cat(frames_prev)
            for m in models:
                todo = [(i, c) for i, c in enumerate(group) if (m.name, c.label) in outcome.evaluators]
                if not todo:
                    continue
                pred = predict_depth(m.model, image_t, image_prev, flow, m.flow_norm, batch=stacked,
                                     precision=m.precision or precision)
                for i, cond in todo:
                    evaluator = outcome.evaluators[(m.name, cond.label)]
                    extra = {"counted": _counted(evaluator, batch, gathered)} if hasattr(evaluator, "count") else {}
                    evaluator.update(pred[i * n:(i + 1) * n], batch["depth"], batch["valid"], frames, **extra)
                    if truths is not None:
                        scorer = outcome.obstacles[(m.name, cond.label)]
                        for depth, truth in zip(pred[i * n:(i + 1) * n, 0].float().cpu().numpy(), truths, strict=True):
                            scorer.update(depth, truth)
            outcome.evaluations += n * len(group)
        outcome.n_frames += n
    if outcome.n_frames == 0:
        raise DataError("sweep: the loader yielded no batch")
    outcome.seconds = time.perf_counter() - tic
    outcome.flow_seconds = flow.seconds if flow is not None else 0.0
    return outcome


def result_rows(
    outcome: SweepOutcome,
    models: Sequence[SweptModel],
    conditions: Sequence[Condition],
    metric_names: Sequence[str],
    param: ParamSpec | None,
) -> list[dict[str, Any]]:
    """Return one table row per (model, condition) evaluated: names, severity, parameter, metrics, DEE, and the
    :func:`obstacle_columns` where the sweep scored obstacles."""
    rows = []
    for m in models:
        for cond in conditions:
            evaluator = outcome.evaluators.get((m.name, cond.label))
            if evaluator is None:
                continue
            metrics = evaluator.compute()
            row: dict[str, Any] = {"model": m.name, "role": m.role, "condition": cond.label,
                                   "corruption": cond.corruption or CLEAN, "severity": cond.severity}
            if param is not None:
                row[param.column] = cond.value if cond.column == param.column else (
                    param.clean_value if cond.corruption is None else None)
            row.update({k: metrics[k] for k in metric_names})
            row["dee"] = depth_estimation_error(metrics["abs_rel"], metrics["delta1"])
            row["n_images"] = evaluator.n_images
            scorer = outcome.obstacles.get((m.name, cond.label))
            if scorer is not None:
                summary = scorer.summary()
                row.update({k: summary[k] for k in obstacle_columns(scorer.settings)})
            rows.append(row)
    return rows
