"""The contract of a depth model: what ``instantiate(cfg.model)`` returns and every task codes against.

Every class a yaml of ``conf/model/`` names satisfies :class:`DepthModel` (tests/models/test_zoo.py checks each
yaml): the FCNs (:class:`~fcndepth.models.fcn.DepthFCN`, :class:`~fcndepth.models.fast.FastDepthFCN`) and the
reference baselines of :mod:`fcndepth.models.baselines` alike.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch


@runtime_checkable
class DepthModel(Protocol):
    """A module that maps a network input (and optionally the intrinsics) to metric depth.

    Attributes:
        inputs: what the model reads, an input kind of :mod:`fcndepth.models.inputs`: ``"image"`` (the RGB frame,
            3 channels) or ``"image+flow"`` (RGB then the normalised flow u, v to the previous frame, 5 channels).
            Camera-aware models compute their extra channels from ``K`` inside ``forward``.
        in_channels: the channel count of that input kind (``input_channels(inputs)``).
        min_depth_m: the nearest depth the model outputs.
        max_depth_m: the farthest depth the model outputs.
        trainable: True for networks the trainer optimises; False for baselines that are fitted or fixed.

    ``isinstance(model, DepthModel)`` checks that these names exist, not their types or ``forward``'s signature.
    """

    inputs: str
    in_channels: int
    min_depth_m: float
    max_depth_m: float
    trainable: bool

    def forward(self, x: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """Return (B, 1, H, W) float32 depth in metres, inside [min_depth_m, max_depth_m].

        Args:
            x: (B, in_channels, H, W) float network input (:func:`fcndepth.models.inputs.assemble_input`).
            K: (B, 3, 3) intrinsics in pixels of the input's resolution, or None; read by the models that
                need it (camera-aware FCNs fall back to a KITTI-like default, ``ground_plane`` raises without it).
        """
        ...
