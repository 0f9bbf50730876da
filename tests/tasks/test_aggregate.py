"""``task=aggregate``: the errors of the task itself (the aggregation of job folders: tests/eval/test_aggregate.py,
and a real multirun: tests/tasks/test_sweep.py, ``TestMultirun``)."""

from __future__ import annotations

import pytest

from fcndepth.tasks import run_task


def test_missing_and_unset_folder(composer, tmp_path):
    compose, _ = composer
    with pytest.raises(ValueError, match="multirun folder not found"):
        run_task(compose(["task=aggregate", f"path={tmp_path / 'nope'}"], experiment=None, base=()))
    with pytest.raises(ValueError, match="task=aggregate needs the multirun folder"):
        run_task(compose(["task=aggregate"], experiment=None, base=()))
    with pytest.raises(ValueError, match="holds no job folders"):
        run_task(compose(["task=aggregate", f"path={tmp_path}"], experiment=None, base=()))
