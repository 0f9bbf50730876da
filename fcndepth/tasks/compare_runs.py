"""``task=compare_runs 'runs=[DIR,...]'``: training runs side by side, a table and a figure (eval/run_comparison.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from fcndepth.errors import ConfigError
from fcndepth.eval.run_comparison import COLUMNS, comparison_figure, run_row
from fcndepth.eval.tables import to_csv, to_markdown
from fcndepth.io.atomic import write_text_atomic
from fcndepth.tasks import output_dir


def run(cfg: DictConfig) -> dict[str, Any]:
    """Write ``compare_runs.{md,csv,png}`` for the folders ``cfg.runs``; return the rows and the files.

    Raises:
        ConfigError: without run folders, or with a ``labels`` list of another length.
        DataError: for a folder that is not a run folder.
    """
    runs = [Path(str(p)) for p in (cfg.get("runs") or [])]
    if not runs:
        raise ConfigError("task=compare_runs needs run folders: python -m fcndepth task=compare_runs 'runs=[A,B]'")
    labels = list(cfg.get("labels") or [None] * len(runs))
    if len(labels) != len(runs):
        raise ConfigError(f"labels: expected {len(runs)} names (one per run), got {len(labels)}")
    rows = [run_row(folder, None if label is None else str(label)) for folder, label in zip(runs, labels, strict=True)]
    out = output_dir(cfg)
    caption = ("Table: runs side by side (their own metrics.json). car_delta1: the synthetic test split's car "
               "sequences; real_*: the real-frame table (KITTI protocol); images_seen = steps x batch size.")
    write_text_atomic(out / "compare_runs.md", to_markdown(rows, list(COLUMNS), caption))
    write_text_atomic(out / "compare_runs.csv", to_csv(rows, list(COLUMNS)))
    figure = comparison_figure(rows, out / "compare_runs.png")
    print(to_markdown(rows, list(COLUMNS), caption))
    return {"rows": rows, "files": {"table": str(out / "compare_runs.md"), "figure": str(figure)}}
