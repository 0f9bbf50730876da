"""``task=compare_runs``: the table and the figure of hand-written run folders, and the task's config errors."""

from __future__ import annotations

import pytest
from PIL import Image

from fcndepth.errors import ConfigError
from fcndepth.tasks import compare_runs
from tests.eval.test_run_comparison import fake_run


def test_task_writes_table_and_figure(compose_cfg, tmp_path):
    a = fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50)
    b = fake_run(tmp_path / "b", 0.5, 0.62, steps=1000, seconds=2400.0, seqs=225)
    out = tmp_path / "out"
    result = compare_runs.run(compose_cfg(["task=compare_runs", f"runs=[{a},{b}]", "labels=[small,big]",
                                           f"paths.output_dir={out}"]))
    assert [r["run"] for r in result["rows"]] == ["small", "big"]
    assert "| big | net | 4500 | 8000 |" in (out / "compare_runs.md").read_text()
    with Image.open(out / "compare_runs.png") as im:
        assert im.format == "PNG" and im.width > 500


def test_task_needs_runs_and_matching_labels(compose_cfg, tmp_path):
    with pytest.raises(ConfigError, match="needs run folders"):
        compare_runs.run(compose_cfg(["task=compare_runs"]))
    a = fake_run(tmp_path / "a", 0.4, 0.55, steps=250, seconds=600.0, seqs=50)
    with pytest.raises(ConfigError, match="expected 1 names"):
        compare_runs.run(compose_cfg(["task=compare_runs", f"runs=[{a}]", "labels=[x,y]"]))
