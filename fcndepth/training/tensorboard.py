"""An optional TensorBoard log of a training run, beside ``history.json`` (``trainer.tensorboard=true``).

It writes the same values as the history (step loss and learning rate, each epoch's training loss, speed and
validation values) into ``<run>/tensorboard/``; view them with ``tensorboard --logdir outputs``. TensorBoard
is an optional extra (``pip install -e ".[tensorboard]"``); asking for the log without it is a ConfigError.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fcndepth.errors import ConfigError


class TensorBoardLog:
    """Scalars of one run in ``folder`` (a no-op when ``enabled`` is False)."""

    def __init__(self, folder: Path, enabled: bool) -> None:
        self.writer = None
        if not enabled:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as exc:
            raise ConfigError("trainer.tensorboard=true needs the tensorboard package: "
                              'pip install -e ".[tensorboard]" (or set trainer.tensorboard=false)') from exc
        self.writer = SummaryWriter(log_dir=str(folder))

    def step(self, step: int, loss: float, lr: float) -> None:
        """Record the training loss and learning rate of optimiser step ``step``."""
        if self.writer is not None:
            self.writer.add_scalar("train/loss", loss, step)
            self.writer.add_scalar("train/lr", lr, step)

    def epoch(self, record: dict[str, Any]) -> None:
        """Record an epoch's history entry: ``train_loss``, ``images_per_s`` and every ``val_*`` value."""
        if self.writer is None:
            return
        step = int(record["step"])
        for key, value in record.items():
            if key in ("epoch", "step", "lr", "seconds") or not isinstance(value, (int, float)):
                continue
            tag = f"val/{key[4:]}" if key.startswith("val_") else f"train/{key}"
            self.writer.add_scalar(tag, float(value), step)
        self.writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
