"""``task=evaluate``: the checkpoint errors (a run that evaluates: tests/tasks/test_train_eval.py, and a
virtual-city model on a KITTI layout: tests/tasks/test_predict.py)."""

from __future__ import annotations

import pytest

from fcndepth.errors import CheckpointError, ConfigError
from fcndepth.tasks import evaluate


class TestEvaluateErrors:
    def test_needs_a_checkpoint(self, compose_cfg):
        with pytest.raises(ConfigError, match="task=evaluate needs a checkpoint"):
            evaluate.run(compose_cfg(["task=evaluate"]))

    def test_missing_checkpoint(self, compose_cfg, tmp_path):
        with pytest.raises(CheckpointError, match="checkpoint not found: .*nothing.pt"):
            evaluate.run(compose_cfg(["task=evaluate", f"ckpt={tmp_path / 'nothing.pt'}"]))

    def test_corrupt_checkpoint(self, compose_cfg, tmp_path):
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"\x00" * 100)
        with pytest.raises(CheckpointError, match="corrupt or unreadable checkpoint .*bad.pt"):
            evaluate.run(compose_cfg(["task=evaluate", f"ckpt={bad}"]))
