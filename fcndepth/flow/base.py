"""The optical-flow backend interface: input checks, conversions, and the per-pair loop for CPU libraries.

Every backend is called as ``backend(image_t, image_prev, batch=None) -> flow`` with ``flow`` (B, 2, H, W)
float32 on ``image_t``'s device, in pixels, on frame t's grid, channel 0 = u (right), 1 = v (down), pointing
to where each pixel of frame t lies in frame t-1, so that
``fcndepth.augment.warp.backward_warp(image_prev, flow)`` reproduces ``image_t`` (DESIGN.md).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from fcndepth.checks import check_image
from fcndepth.errors import ConfigError, ShapeError

# ITU-R BT.601 luma weights, the ones OpenCV's RGB2GRAY uses, so gray frames match cv2.cvtColor.
LUMA_WEIGHTS = (0.299, 0.587, 0.114)


def check_frame_pair(image_t: torch.Tensor, image_prev: torch.Tensor) -> None:
    """Raise ShapeError unless both frames are float (B, C, H, W) in [0, 1] with the same B, C (1 or 3), H, W.

    Raises:
        ShapeError: naming both shapes when sizes differ, or saying which frame is grayscale and which colour.
    """
    check_image(image_t, "image_t", channels=None)
    check_image(image_prev, "image_prev", channels=None)
    for name, img in (("image_t", image_t), ("image_prev", image_prev)):
        if img.shape[1] not in (1, 3):
            raise ShapeError(f"{name}: expected 1 (grayscale) or 3 (RGB) channels, got shape {tuple(img.shape)}")
    if image_t.shape[1] != image_prev.shape[1]:
        kinds = {1: "grayscale", 3: "colour"}
        raise ShapeError(
            f"image_t is {kinds[image_t.shape[1]]} {tuple(image_t.shape)} but image_prev is "
            f"{kinds[image_prev.shape[1]]} {tuple(image_prev.shape)}: both frames of a pair must have the same channels"
        )
    if image_t.shape != image_prev.shape:
        raise ShapeError(
            f"image_t {tuple(image_t.shape)} and image_prev {tuple(image_prev.shape)} differ in size: "
            "flow needs two frames of the same batch size and (H, W)"
        )


def to_gray(images: torch.Tensor) -> torch.Tensor:
    """Return (B, H, W) float grayscale of a (B, 1|3, H, W) batch (BT.601 luma for RGB)."""
    if images.shape[1] == 1:
        return images[:, 0]
    w = torch.tensor(LUMA_WEIGHTS, dtype=images.dtype, device=images.device)
    return torch.einsum("bchw,c->bhw", images, w)


def to_gray_uint8(images: torch.Tensor) -> np.ndarray:
    """Return (B, H, W) uint8 grayscale (rounded) of a (B, 1|3, H, W) float batch in [0, 1], on the CPU.

    The luma sum runs as three in-place passes with the weights scaled to 0-255 (several times faster than a
    channel contraction on CPU).
    """
    x = images.detach().float()
    if x.shape[1] == 1:
        gray = x[:, 0] * 255.0
    else:
        gray = x[:, 0] * (LUMA_WEIGHTS[0] * 255.0)
        gray.add_(x[:, 1], alpha=LUMA_WEIGHTS[1] * 255.0).add_(x[:, 2], alpha=LUMA_WEIGHTS[2] * 255.0)
    return gray.round_().clamp_(0, 255).to(torch.uint8).cpu().numpy()


def settings_key(name: str, settings: Mapping[str, Any]) -> str:
    """Return a 16-hex-digit stable hash of a backend's name and settings (JSON with sorted keys)."""
    text = json.dumps({"backend": name, **settings}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


class FlowBackend:
    """Base class of the flow backends.

    Subclasses set ``name`` and implement :meth:`_compute` (the checked batch) and :meth:`settings`;
    :meth:`__call__` checks the frames, runs without gradients and returns float32 on ``image_t``'s device.

    Attributes:
        name: the backend's name (the yaml's name in ``conf/flow``).
        needs_batch: True when the backend reads the batch (``gt``), not the frames.
        reads_frames: False when the flow does not depend on the frames at all (``zero``).
    """

    name: str = "base"
    needs_batch: bool = False
    reads_frames: bool = True

    def settings(self) -> dict[str, Any]:
        """Return the settings that change the flow this backend computes (for :meth:`config_key`)."""
        return {}

    def config_key(self) -> str:
        """Return a stable hash of the backend's name and settings; caches key their files by it."""
        return settings_key(self.name, self.settings())

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v}" for k, v in self.settings().items())
        return f"{self.name}({args})"

    def __call__(
        self,
        image_t: torch.Tensor,
        image_prev: torch.Tensor,
        batch: Mapping[str, Any] | None = None,
    ) -> torch.Tensor:
        """Return the flow (B, 2, H, W) float32 on frame t's grid pointing into frame t-1, in pixels.

        Args:
            image_t: (B, C, H, W) frame t, float in [0, 1], C = 3 (RGB) or 1 (grayscale).
            image_prev: (B, C, H, W) frame t-1, same shape as ``image_t``.
            batch: the batch the frames came from (read only by backends with ``needs_batch``).

        Raises:
            ShapeError: when the frames are not a valid pair (size or channel mismatch, range, rank).
        """
        check_frame_pair(image_t, image_prev)
        with torch.no_grad():
            flow = self._compute(image_t, image_prev, batch)
        return flow.to(device=image_t.device, dtype=torch.float32)

    def _compute(
        self, image_t: torch.Tensor, image_prev: torch.Tensor, batch: Mapping[str, Any] | None
    ) -> torch.Tensor:
        """Return (B, 2, H, W) flow for checked frames (any device or float dtype; the caller converts)."""
        raise NotImplementedError(f"{type(self).__name__} must implement _compute")


def check_source_for(backend: FlowBackend, provides: frozenset[str] | set[str], description: str) -> None:
    """Raise ConfigError when ``backend`` needs ground-truth flow that a data source does not provide.

    Call it once before a loop (trainer, evaluation) to fail at start rather than at the first batch.

    Args:
        backend: a flow backend.
        provides: the source's ``provides`` set.
        description: the source's ``describe()`` line, for the message.
    """
    if backend.needs_batch and "flow_gt" not in provides:
        raise ConfigError(f"flow=gt needs a dataset with ground-truth flow; {description} has none")
