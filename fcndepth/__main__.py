"""``python -m fcndepth``: compose the config and run the task it names (default: train_eval).

Under ``torchrun`` every process runs this module. They must share one run folder, but Hydra names the
folder from the clock (microseconds), which differs between processes: so, unless ``hydra.run.dir`` is
given, the folder is named from torchrun's run id (``TORCHELASTIC_RUN_ID``, the same in every process of
a job), and processes other than rank 0 do not write Hydra's ``.hydra/`` copy of the config.

Errors of the project's own classes (:class:`fcndepth.errors.FcnDepthError`: bad input, not bugs) print one
line, ``error: <message>``, on stderr and exit with status 2; ``HYDRA_FULL_ERROR=1`` shows their traceback
instead. Any other exception is a bug and keeps Hydra's traceback (status 1). Under ``-m`` (multirun) a job
that fails with a project error is marked failed and the rest of the batch still runs, as for any failing
job; Hydra then ends the sweep with ``Error executing job with overrides: [...]`` and the ``error:`` line
(no traceback) and status 1.
"""

from __future__ import annotations

import os
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from hydra.types import RunMode
from omegaconf import DictConfig, open_dict

from fcndepth.errors import project_error
from fcndepth.options import record_choices
from fcndepth.speed.runtime import apply_runtime
from fcndepth.tasks import run_task

#: The exit status of a run stopped by a project error (bad input); Python's own 1 stays for bugs.
ERROR_EXIT_STATUS = 2


class JobFailed(CompactHydraException):
    """A multirun job's project error; Hydra prints a CompactHydraException as its message, without a traceback."""


def torchrun_overrides(argv: list[str], env: dict[str, str]) -> list[str]:
    """Return the Hydra overrides a torchrun process needs so that all processes share one run folder.

    Raises:
        SystemExit: under a multi-node launcher that gives no run id, asking for ``hydra.run.dir``.
    """
    if int(env.get("WORLD_SIZE", "1")) <= 1:
        return []
    extra = []
    if not any(a.startswith("hydra.run.dir=") for a in argv):
        run_id = env.get("TORCHELASTIC_RUN_ID", "none")
        if run_id in ("", "none"):
            raise SystemExit(
                "fcndepth under a distributed launcher without a run id: pass hydra.run.dir=FOLDER (the same "
                "for every process), or launch with torchrun --rdzv-id=JOB_ID (or --standalone on one machine)"
            )
        extra.append(f"hydra.run.dir=${{paths.log_dir}}/${{task.name}}/torchrun/{run_id}")
    if int(env.get("RANK", "0")) > 0:
        extra.append("hydra.output_subdir=null")
    return extra


@hydra.main(version_base="1.3", config_path="pkg://fcndepth.conf", config_name="config")
def main(cfg: DictConfig) -> float | None:
    """Run one job; return the task's objective (for Hydra sweepers) where it has one.

    Before the task: Hydra's runtime choices are recorded in ``cfg.choices`` and the ``runtime`` node is applied.
    A project error ends the run with one ``error:`` line and status 2 (see the module docstring).
    """
    with open_dict(cfg):
        record_choices(cfg, HydraConfig.get().runtime.choices)
    apply_runtime(cfg.get("runtime"))
    try:
        result = run_task(cfg) or {}
    except Exception as exc:
        error = project_error(exc)
        if error is None or os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        if HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN:
            # Exiting here would end the whole sweep at its first failing job; let Hydra mark this one failed.
            raise JobFailed(f"error: {error}") from exc
        print(f"error: {error}", file=sys.stderr)
        sys.exit(ERROR_EXIT_STATUS)
    objective = result.get("objective")
    return float(objective) if objective is not None else None


if __name__ == "__main__":
    sys.argv += torchrun_overrides(sys.argv[1:], dict(os.environ))
    main()
