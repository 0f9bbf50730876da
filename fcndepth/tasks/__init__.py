"""Tasks: each module ``fcndepth.tasks.<name>`` defines ``run(cfg) -> dict`` and has ``conf/task/<name>.yaml``.

The CLI composes the config and calls :func:`run_task`, which imports the module that ``cfg.task.name``
names. The dict a task returns may hold ``"objective"``, a float a Hydra sweeper can optimise.
"""

from __future__ import annotations

import importlib
from typing import Any

from omegaconf import DictConfig

from fcndepth.errors import ConfigError
from fcndepth.options import options
from fcndepth.run_folder import output_dir

__all__ = ["known_tasks", "output_dir", "run_task"]


def known_tasks() -> list[str]:
    """Return the task names, one per yaml in the installed ``conf/task`` folder."""
    return options("task")


def run_task(cfg: DictConfig) -> dict[str, Any]:
    """Run the task that ``cfg.task.name`` names and return its result dict.

    Raises:
        ConfigError: if no task of that name exists (the message lists the known ones).
    """
    name = cfg.task.name
    if name not in known_tasks():
        raise ConfigError(f"task: unknown task {name!r}; known tasks: {', '.join(known_tasks())}")
    module = importlib.import_module(f"fcndepth.tasks.{name}")
    return module.run(cfg)
