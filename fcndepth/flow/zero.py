"""``flow=zero``: no motion at all, for the ablation that shows what the flow input adds."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch

from fcndepth.flow.base import FlowBackend


class ZeroFlow(FlowBackend):
    """Return zero flow of the frames' size (a model with flow inputs then sees no motion cue).

    Example:
        >>> img = torch.rand(2, 3, 4, 5)
        >>> ZeroFlow()(img, img).shape
        torch.Size([2, 2, 4, 5])
    """

    name = "zero"
    reads_frames = False

    def _compute(
        self, image_t: torch.Tensor, image_prev: torch.Tensor, batch: Mapping[str, Any] | None
    ) -> torch.Tensor:
        b, _, h, w = image_t.shape
        return torch.zeros(b, 2, h, w, dtype=torch.float32, device=image_t.device)
