"""An exponential moving average of a network's weights, the weights a run's checkpoints give to inference.

Averaging the weights along the last part of training (Polyak averaging; the EMA of timm's ``ModelEmaV2``, the
stochastic weight averaging of Izmailov et al. 2018 and Cha et al.'s SWAD for domain generalisation) gives a
network in a flatter region of the loss than the last step's, and one that depends less on which batches came
last: short runs of the main job differ a lot from seed to seed (docs/training.md).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from fcndepth.errors import ConfigError


def check_decay(decay: float | None) -> float | None:
    """Return ``decay`` (None: no average) after checking ``0 < decay < 1``.

    Raises:
        ConfigError: naming ``trainer.ema_decay``.
    """
    if decay is None:
        return None
    d = float(decay)
    if not 0.0 < d < 1.0:
        raise ConfigError(f"trainer.ema_decay must be in (0, 1) or null, got {decay}")
    return d


class WeightAverage:
    """Keep ``module``, a copy of a network whose floating-point weights and buffers follow an EMA of the original's.

    After update ``n`` (counted from 1) every floating-point tensor ``a`` of the copy becomes
    ``d_n · a + (1 − d_n) · w`` for the network's tensor ``w``, with ``d_n = min(decay, n / (n + 9))``: the
    first update copies the weights (``d_1 = 0.1`` weighs the initial copy little) and the average reaches its
    full window of about ``1 / (1 − decay)`` steps after some tens of steps, so a short run is not averaged with
    its random initialisation. Integer buffers (BatchNorm's batch counter) are copied.

    Args:
        model: the network being trained (its weights are read, never written).
        decay: the longest-run decay, in (0, 1).
    """

    def __init__(self, model: nn.Module, decay: float) -> None:
        self.decay = check_decay(decay)
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.updates = 0

    def factor(self) -> float:
        """Return the decay the next update uses."""
        n = self.updates + 1
        return min(self.decay, n / (n + 9))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """Move the average one step towards ``model``'s current weights and buffers."""
        d = self.factor()
        ours = self.module.state_dict()
        for name, value in model.state_dict().items():
            avg = ours[name]
            if avg.is_floating_point():
                avg.mul_(d).add_(value.detach().to(avg.dtype), alpha=1.0 - d)
            else:
                avg.copy_(value)
        self.updates += 1

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Return the averaged network's state dict."""
        return self.module.state_dict()

    def load(self, weights: dict[str, torch.Tensor], updates: int) -> None:
        """Restore an average saved as ``weights`` after ``updates`` updates."""
        self.module.load_state_dict(weights)
        self.updates = int(updates)
