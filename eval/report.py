"""``report.md``: the results table laid out like the paper's (metric rows, one column per model), the run's
facts, further sections (the obstacle tables), the qualitative figure and the training curves.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from fcndepth.eval.formulas import METRIC_NAMES, metric_rows
from fcndepth.eval.tables import to_markdown, write_tables
from fcndepth.io.atomic import write_text_atomic

REFERENCE_NOTES = {
    "median_depth": "the training set's median depth everywhere",
    "ground_plane": "the depth of a flat road from the intrinsics and the camera height (far cap above the horizon)",
    "street_canyon": "the same road between two vertical walls 12 m to either side of the camera, the nearer surface",
}


def results_rows(results: Mapping[str, Mapping[str, float]],
                 names: Sequence[str] = METRIC_NAMES) -> tuple[list[dict[str, Any]], list[str]]:
    """Return the paper-style rows (``metric`` + one column per model) and the column order."""
    return metric_rows(results, names), ["metric", *results.keys()]


def results_caption(protocol: str, facts: Mapping[str, Any], references: Sequence[str]) -> str:
    """Return the caption under the results table: data, split, protocol, flow, and what the reference rows are."""
    parts = [f"{facts.get('data', 'data')}, split {facts.get('split', '?')}, {facts.get('n_images', '?')} images",
             f"protocol: {protocol}"]
    if facts.get("flow"):
        parts.append(f"flow: {facts['flow']}")
    notes = [f"{r} = {REFERENCE_NOTES.get(r, 'reference')}" for r in references]
    if notes:
        parts.append("reference columns: " + "; ".join(notes))
    return "Table: " + ". ".join(parts) + "."


def write_report(
    out_dir: str | os.PathLike,
    title: str,
    results: Mapping[str, Mapping[str, float]],
    protocol: str,
    facts: Mapping[str, Any],
    references: Sequence[str] = (),
    figures: Mapping[str, str | os.PathLike] | None = None,
    training: Mapping[str, Any] | None = None,
    extra_tables: Mapping[str, tuple[str, Mapping[str, Mapping[str, float]], str]] | None = None,
    sections: Sequence[tuple[str, str]] = (),
) -> Path:
    """Write ``out_dir/report.md`` and the results table as ``out_dir/results.{md,csv,tex,json}``; return the report.

    Args:
        out_dir: the run folder.
        title: the report's heading.
        results: column (model) name -> its metrics; the evaluated model first, then the references.
        protocol: the evaluator's one-line protocol (``DepthEvaluator.describe()``).
        facts: run facts listed under the heading (checkpoint, model, data, split, n_images, flow, precision...).
        references: which columns are reference baselines (explained in the caption).
        figures: caption -> PNG path (made relative to ``out_dir`` in the Markdown).
        training: the training summary (epochs, steps, best value, seconds), if this run trained.
        extra_tables: name -> (section heading, results, caption) of further tables in the same layout (the
            real-frame table), each also written as ``results_<name>.{md,csv,tex,json}``.
        sections: (heading, Markdown) of further sections written after the tables, as they come (the obstacle
            tables of :meth:`fcndepth.eval.obstacle_report.ObstacleResults.write`).
    """
    out_dir = Path(out_dir)
    rows, columns = results_rows(results)
    caption = results_caption(protocol, facts, references)
    write_tables(out_dir / "results", rows, columns, caption)
    lines = [f"# {title}", ""]
    lines += [f"- **{k}**: {v}" for k, v in facts.items() if v is not None]
    lines += ["", "## Results", "", to_markdown(rows, columns, caption)]
    for stem, (heading, extra, extra_caption) in (extra_tables or {}).items():
        extra_rows, extra_columns = results_rows(extra)
        write_tables(out_dir / f"results_{stem}", extra_rows, extra_columns, extra_caption)
        lines += [f"## {heading}", "", to_markdown(extra_rows, extra_columns, extra_caption)]
    for heading, markdown in sections:
        lines += [f"## {heading}", "", markdown.rstrip() + "\n"]
    if training:
        lines += ["## Training", ""]
        lines += [f"- **{k}**: {_fmt(v)}" for k, v in training.items() if v is not None and k != "history"]
        lines.append("")
    for label, path in (figures or {}).items():
        rel = os.path.relpath(Path(path), out_dir)
        lines += [f"## {label}", "", f"![{label}]({rel})", ""]
    path = out_dir / "report.md"
    write_text_atomic(path, "\n".join(lines).rstrip() + "\n")
    return path


def _fmt(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)
