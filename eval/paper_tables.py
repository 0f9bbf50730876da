"""The paper's tables beside a multirun's own numbers, in the paper's layout, written by the multirun aggregate.

An experiment names the published tables it reproduces in a top-level ``paper_tables`` list of its config
(``conf/experiment/paper_*.yaml``), for example ``paper_t1``::

    paper_tables:
      - table: table1            # a key of fcndepth.eval.paper_values.TABLES
        by: model                # what tells our columns apart: a config group (each job's choice of it) or
                                 # ``condition`` (the sweep's conditions: clean, paper_blur3, ...)
        columns:                 # our value -> the paper's column it stands beside
          fcn_image: single_image
          fcn_flow: image_flow

:func:`write_paper_tables` reads the list from the first finished job's ``.hydra/config.yaml`` and each job's
choice of ``by`` from its ``.hydra/hydra.yaml`` (``hydra.runtime.choices``), so ``task=aggregate path=DIR`` redoes
the tables from the job folders alone. Each table goes to ``paper_<table>.{md,csv,tex,json}`` in the multirun
folder: one row per metric the paper reports (:data:`~fcndepth.eval.paper_values.PAPER_METRICS`), then the
columns ``metric``, ``better``, for each of the paper's columns in its order ``ours: <label>`` (every job or
condition mapped to it) and ``paper: <label>``, then our columns the paper has no counterpart for, the reference
models (first job, clean frames), and, where two or more of our columns have a paper counterpart, the column
that wins each metric in ours and in the paper (``best (ours)``, ``best (paper)``, ``same winner``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from fcndepth.errors import ConfigError
from fcndepth.eval.formulas import HIGHER_IS_BETTER
from fcndepth.eval.paper_values import CITATION, PAPER_METRICS, PaperTable, paper_table
from fcndepth.eval.tables import write_tables

if TYPE_CHECKING:
    from fcndepth.eval.aggregate import Job

CONDITION = "condition"
SPEC_KEY = "paper_tables"
SI_NOTE = ("si_log and the paper's own SI are the same quantity: Eigen et al.'s scale-invariant log error mean d² − "
           "(mean d)², d = ln pred − ln gt, per image, without a square root, averaged over images.")


@dataclass(frozen=True)
class TableSpec:
    """One published table an experiment reproduces: which, what tells our columns apart, how they map."""

    table: PaperTable
    by: str
    columns: Mapping[str, str]


@dataclass(frozen=True)
class OurColumn:
    """One of our columns: the job, its row (the model under test) and the paper column it stands beside."""

    label: str
    key: str
    row: Mapping[str, Any]
    paper_key: str | None
    job: Job


def parse_specs(node: Any) -> list[TableSpec]:
    """Return the table specs of an experiment's ``paper_tables`` list (None or empty: none).

    Raises:
        ConfigError: for an entry that is not a mapping of ``table``, ``by`` and ``columns``, an unknown table, or
            a column the table does not have.
    """
    if isinstance(node, (DictConfig, ListConfig)):
        node = OmegaConf.to_container(node, resolve=True)
    if not node:
        return []
    if not isinstance(node, list):
        raise ConfigError(f"{SPEC_KEY}: expected a list of {{table, by, columns}}, got {node!r}")
    specs = []
    for i, entry in enumerate(node):
        at = f"{SPEC_KEY}[{i}]"
        if not isinstance(entry, dict) or set(entry) != {"table", "by", "columns"}:
            raise ConfigError(f"{at}: expected a mapping with exactly table, by and columns, got {entry!r}")
        table = paper_table(str(entry["table"]))
        columns = entry["columns"]
        if not isinstance(columns, dict) or not columns:
            raise ConfigError(f"{at}.columns: expected a mapping of our values to {table.key}'s columns, got "
                              f"{columns!r}")
        for paper_key in columns.values():
            table.column(str(paper_key))
        specs.append(TableSpec(table, str(entry["by"]), {str(k): str(v) for k, v in columns.items()}))
    return specs


def _hydra_file(job: Job, name: str) -> DictConfig | None:
    path = job.folder / ".hydra" / name if job.folder is not None else None
    return OmegaConf.load(path) if path is not None and path.is_file() else None


def job_specs(jobs: Sequence[Job]) -> list[TableSpec]:
    """Return the table specs in the config of the first finished job (none where it names no paper table)."""
    for job in jobs:
        if job.result is None:
            continue
        cfg = _hydra_file(job, "config.yaml")
        return parse_specs(OmegaConf.select(cfg, SPEC_KEY)) if cfg is not None else []
    return []


def _choice(job: Job, group: str) -> str | None:
    hydra = _hydra_file(job, "hydra.yaml")
    choices = OmegaConf.select(hydra, "hydra.runtime.choices") if hydra is not None else None
    if choices is None:
        return None
    value = OmegaConf.to_container(choices).get(group)
    return None if value is None else str(value)


def _model_rows(job: Job) -> list[Mapping[str, Any]]:
    return [r for r in job.result["rows"] if r.get("role", "model") == "model"]


def our_columns(spec: TableSpec, jobs: Sequence[Job], elsewhere: frozenset[str] = frozenset()) -> list[OurColumn]:
    """Return our columns of one table: per finished job its clean row (``by`` a group) or every condition's row.

    Args:
        spec: the table.
        jobs: the multirun's jobs.
        elsewhere: values that another table of the experiment maps (a 40 m network in the 200 m table): left out
            here; a value no table maps is a column of its own, marked as not in the paper.
    """
    found: list[tuple[Job, str, Mapping[str, Any]]] = []
    for job in jobs:
        if job.result is None:
            continue
        if spec.by == CONDITION:
            found += [(job, str(r["condition"]), r) for r in _model_rows(job)]
            continue
        clean = next((r for r in _model_rows(job) if r.get("condition") == "clean"), None)
        value = _choice(job, spec.by)
        if clean is not None:
            found.append((job, value if value is not None else job.variant, clean))

    def label(key: str) -> str:
        paper_key = spec.columns.get(key)
        return spec.table.column(paper_key).label if paper_key else f"{key} (not in the paper)"

    found = [(job, key, row) for job, key, row in found if key in spec.columns or key not in elsewhere]
    counts = Counter(label(key) for _, key, _ in found)
    # Two of our columns under one label (two jobs mapped to one paper column, a condition sweep of two variants):
    # the job's variant tells them apart.
    return [OurColumn(label(key) + (f" [{job.variant}]" if counts[label(key)] > 1 else ""), key, row,
                      spec.columns.get(key), job) for job, key, row in found]


def _best(values: Mapping[str, float | None], metric: str) -> str | None:
    """Return the key of the best value (None where fewer than two are known, or two share the best)."""
    scored = {k: float(v) for k, v in values.items() if v is not None and not math.isnan(float(v))}
    if len(scored) < 2:
        return None
    best = (max if HIGHER_IS_BETTER[metric] else min)(scored.values())
    winners = [k for k, v in scored.items() if v == best]
    return winners[0] if len(winners) == 1 else None  # a tie has no winner


def paper_layout(spec: TableSpec, ours: Sequence[OurColumn]) -> tuple[list[dict[str, Any]], list[str]]:
    """Return the rows and columns of one table in the paper's layout (see the module docstring).

    Args:
        spec: the table.
        ours: its columns of ours (:func:`our_columns`); the reference models come from the first one's job,
            which scored them under the same protocol.
    """
    cells: dict[str, tuple[str, Any]] = {}  # column -> ("ours", row) or ("paper", PaperColumn)
    for col in spec.table.columns:
        for our in (c for c in ours if c.paper_key == col.key):
            cells[f"ours: {our.label}"] = ("ours", our.row)
        cells[f"paper: {col.label}"] = ("paper", col)
    for our in (c for c in ours if c.paper_key is None):
        cells[f"ours: {our.label}"] = ("ours", our.row)
    for ref in ours[0].job.result["rows"] if ours else []:
        if ref.get("role") == "reference" and ref.get("condition") == "clean":
            cells[f"{ref['model']} (reference, ours)"] = ("ours", ref)
    columns = ["metric", "better", *cells]
    mapped = [c for c in ours if c.paper_key is not None]
    paper_cols = [spec.table.column(k) for k in dict.fromkeys(c.paper_key for c in mapped)]
    compare = len(paper_cols) >= 2
    if compare:
        columns += ["best (ours)", "best (paper)", "same winner"]
    rows = []
    for metric in PAPER_METRICS:
        row: dict[str, Any] = {"metric": metric, "better": "higher" if HIGHER_IS_BETTER[metric] else "lower"}
        for name, (kind, source) in cells.items():
            row[name] = source.get(metric) if kind == "ours" else source.values.get(metric)
        if compare:
            best_ours = _best({str(i): c.row.get(metric) for i, c in enumerate(mapped)}, metric)
            best_paper = _best({c.key: c.values.get(metric) for c in paper_cols}, metric)
            winner = mapped[int(best_ours)] if best_ours is not None else None
            row["best (ours)"] = winner.label if winner is not None else None
            row["best (paper)"] = spec.table.column(best_paper).label if best_paper is not None else None
            row["same winner"] = None
            if winner is not None and best_paper is not None:
                row["same winner"] = "yes" if winner.paper_key == best_paper else "no"
        rows.append(row)
    return rows, columns


def paper_caption(spec: TableSpec, ours: Sequence[OurColumn], jobs: Sequence[Job]) -> str:
    """Return the caption of one table: what the paper compares, on what, and our protocol beside it."""
    table = spec.table
    text = f"The paper's Table {table.number} ({CITATION}): {table.compares}. Paper: {table.data}. "
    if ours:
        protocol = ours[0].job.result.get("protocol") or {}
        metrics = protocol.get("metrics_text", protocol.get("metrics"))
        differ = "; ".join(f"{c.label}: {m}" for c in ours
                           if (m := (c.job.result.get("protocol") or {}).get("metrics_text")) != metrics)
        by = "condition" if spec.by == CONDITION else f"the jobs' choice of {spec.by}"
        text += (f"Ours: {protocol.get('data')}, split {protocol.get('split')!r}, {protocol.get('n_frames')} frames; "
                 f"metrics {metrics}" + (f" (other metrics for {differ})" if differ else "")
                 + f"; flow {protocol.get('flow')}; our columns by {by}. Where our data is not the paper's, compare "
                 "which column wins and rough levels, not values. ")
    else:
        text += "Ours: no finished job for this table. "
    text += SI_NOTE
    notes = " ".join(f"Paper, {c.label}, {metric}: {note}." for c in table.columns for metric, note in c.notes.items())
    missing = "; ".join(f"job {j.index} ({j.variant}): {j.problem}" for j in jobs if j.result is None)
    return text + (f" {notes}" if notes else "") + (f" MISSING JOBS: {missing}." if missing else "")


def write_paper_tables(folder: Path, jobs: Sequence[Job]) -> dict[str, Path]:
    """Write every paper table the jobs' config names into ``folder``; return the Markdown files by table key.

    Raises:
        ConfigError: for a ``paper_tables`` list that names an unknown table or column.
    """
    files = {}
    specs = job_specs(jobs)
    for spec in specs:
        elsewhere = frozenset(k for other in specs if other.by == spec.by for k in other.columns) - set(spec.columns)
        ours = our_columns(spec, jobs, elsewhere)
        rows, columns = paper_layout(spec, ours)
        written = write_tables(folder / f"paper_{spec.table.key}", rows, columns,
                               caption=paper_caption(spec, ours, jobs))
        files[f"paper_{spec.table.key}"] = written["md"]
    return files
