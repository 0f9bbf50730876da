"""Helpers of the task tests: the tiny sweep's overrides, the tiny virtual city, a task's yaml read on its own."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from tests.conftest import SHARED_DATA

# The sweep tasks on the tiny virtual city, with the default model trained once (1 epoch) and cached.
TINY = ["data=virtual_city_tiny", "model=fcn_flow_small", "trainer.epochs=1", "trainer.batch_size=2",
        "trainer.progress=false", "task.progress=false"]

# One test sequence of the tiny virtual city: the flow tasks that read the configured data.
CITY = ["data=virtual_city_tiny", "data.sequences={test: 1}"]


def task_cfg(name: str, tmp_path: Path, **task: object) -> DictConfig:
    """The task's yaml from the installed conf/task, with the paths it needs and ``task`` overrides."""
    node = OmegaConf.create((files("fcndepth.conf") / "task" / f"{name}.yaml").read_text(encoding="utf-8"))
    cfg = OmegaConf.create({"seed": 0, "paths": {"output_dir": str(tmp_path / "run"),
                                                  "cache_dir": str(tmp_path / "cache")}})
    cfg.task = node
    cfg.task.middlebury_dir = str(SHARED_DATA / "middlebury_flow")
    for key, value in task.items():
        cfg.task[key] = value
    return cfg
