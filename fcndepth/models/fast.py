"""A depth FCN designed for speed on CPUs (oneDNN, bf16 on AMX): the paper's layout, cheaper layers.

The same encoder as :class:`~fcndepth.models.fcn.DepthFCN` (:class:`~fcndepth.models.layers.Encoder`: 3×3
convolutions, strides 2, 2, 2, 1, 2, ×16 down, ReLU, no pooling), but every upsampling is a *sub-pixel*
convolution instead of a transposed one: a convolution computes ``r²·C`` channels at low resolution and
``pixel_shuffle(r)`` rearranges them into ``C`` channels at ``r×`` the resolution (Shi et al., CVPR 2016).
With a 1×1 kernel this is exactly a transposed convolution with kernel = stride = r
(tests/speed/test_fast_model.py checks the identity); the 3×3 convolution after it supplies the spatial
context that the overlapping kernels of ``DepthFCN``'s transposed convolutions had. The reason is speed: a
profile of ``DepthFCN`` under bf16 showed its transposed convolutions on the slow non-oneDNN path (the last
one, with one output channel, alone about a third of the forward pass at 128×416), while plain convolutions
run on oneDNN / AMX.

Decoder: ×2 sub-pixel up to 1/8, optional concatenation with the encoder's 1/8 features and a 3×3
convolution that fuses them; the same to 1/4; then a 3×3 convolution to 16 channels shuffled ×4 to one
score per pixel, turned into metres by :class:`~fcndepth.models.layers.LogDepthHead` (the same depth
parametrisation as every FCN here).

``separable=True`` splits every 3×3 convolution after the first into depthwise 3×3 + pointwise 1×1
(MobileNet style, about 8× fewer FLOPs at these widths); the benchmark shows whether that pays on a CPU,
where depthwise layers move many bytes per multiply-add.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from fcndepth.models.camera import CameraCues, check_intrinsics
from fcndepth.models.inputs import input_channels
from fcndepth.models.layers import (
    Encoder,
    LogDepthHead,
    check_depth_range,
    check_model_input,
    checks_enabled,
    conv3x3_relu,
    positive_ints,
)

# Channels of the last convolution before the ×4 shuffle: 4² = one score per output pixel.
FINAL_SHUFFLE = 4


def subpixel_up(in_channels: int, out_channels: int, factor: int = 2) -> nn.Sequential:
    """Return a 1×1 convolution to ``factor² · out_channels`` → ``pixel_shuffle(factor)`` → ReLU (×factor in H, W)."""
    return nn.Sequential(
        nn.Conv2d(in_channels, factor * factor * out_channels, 1),
        nn.PixelShuffle(factor),
        nn.ReLU(inplace=True),
    )


class FastDepthFCN(Encoder):
    """Return metric depth from an RGB frame (optionally with flow) through a speed-oriented FCN.

    The encoder stages ``enc1`` … ``enc5`` are :class:`~fcndepth.models.layers.Encoder`'s; the decoder is
    ``up1``, ``fuse1``, ``up2``, ``fuse2``, ``score``, ``shuffle`` and ``head``.

    Args:
        inputs: ``"image"`` (3 channels) or ``"image+flow"`` (5 channels: RGB then normalised u, v).
        widths: output channels of the five encoder convolutions.
        decoder_widths: channels of the decoder at 1/8 and at 1/4 resolution.
        skip: concatenate the encoder features at 1/8 and 1/4 into the decoder before its fusing 3×3 convs.
        separable: depthwise-separable 3×3 convolutions after the first layer.
        min_depth_m: nearest depth the network can output.
        max_depth_m: farthest depth the network can output.
        camera_channels, camera_height_m, ground_prior, ground_prior_far_m, street_half_width_m, road_anchor:
            the camera-aware options of :class:`~fcndepth.models.fcn.DepthFCN`, the same code
            (``self.cues``, :class:`~fcndepth.models.camera.CameraCues`); all off by default.

    Raises:
        ConfigError: on an unknown input kind, width lists of the wrong length or non-positive widths,
            or an empty depth range.

    Shape:
        - Input: (B, C, H, W) with C = 3 or 5 and H, W multiples of 16; ``K`` (B, 3, 3) or None.
        - Output: (B, 1, H, W) float32 depth in metres, inside (min_depth_m, max_depth_m).

    Example:
        >>> net = FastDepthFCN(widths=(8, 8, 16, 16, 32), decoder_widths=(16, 8))
        >>> net(torch.rand(2, 5, 32, 64)).shape
        torch.Size([2, 1, 32, 64])
    """

    trainable = True

    def __init__(
        self,
        inputs: str = "image+flow",
        widths: Sequence[int] = (32, 64, 128, 128, 256),
        decoder_widths: Sequence[int] = (128, 64),
        skip: bool = True,
        separable: bool = False,
        min_depth_m: float = 0.5,
        max_depth_m: float = 200.0,
        camera_channels: bool = False,
        camera_height_m: float = 1.65,
        ground_prior: bool = False,
        ground_prior_far_m: float = 80.0,
        street_half_width_m: float = 0.0,
        road_anchor: bool = False,
    ) -> None:
        in_channels = input_channels(str(inputs))
        min_depth_m, max_depth_m = check_depth_range(min_depth_m, max_depth_m, "model")
        cues = CameraCues(min_depth_m, max_depth_m, camera_channels, camera_height_m, ground_prior,
                          ground_prior_far_m, street_half_width_m, road_anchor)
        super().__init__(in_channels + cues.extra_channels, widths, separable=bool(separable))
        self.cues = cues
        self.inputs = str(inputs)
        self.in_channels = in_channels
        self.widths = self.num_ch_enc
        self.decoder_widths = positive_ints(decoder_widths, 2, "model.decoder_widths")
        self.skip = bool(skip)
        self.separable = bool(separable)
        self.min_depth_m, self.max_depth_m = min_depth_m, max_depth_m
        w, (d1, d2) = self.widths, self.decoder_widths
        extra3, extra2 = (w[2], w[1]) if self.skip else (0, 0)
        self.up1 = subpixel_up(w[4], d1)
        self.fuse1 = conv3x3_relu(d1 + extra3, d1, separable=self.separable)
        self.up2 = subpixel_up(d1, d2)
        self.fuse2 = conv3x3_relu(d2 + extra2, d2, separable=self.separable)
        self.score = nn.Conv2d(d2, FINAL_SHUFFLE * FINAL_SHUFFLE, 3, padding=1)
        self.shuffle = nn.PixelShuffle(FINAL_SHUFFLE)
        self.head = LogDepthHead(self.min_depth_m, self.max_depth_m)
        # Zero bias and small weights in the score layer: the untrained net predicts about the geometric
        # mean of the range everywhere instead of saturating the sigmoid at one end (as DepthFCN does).
        nn.init.zeros_(self.score.bias)
        nn.init.normal_(self.score.weight, std=1e-3)

    def forward(self, x: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """Return (B, 1, H, W) depth in metres for the input ``x`` and intrinsics ``K`` (B, 3, 3).

        ``K`` is read only with the camera options (None: the KITTI-like default for the input size).

        Raises:
            ShapeError: if ``x`` is not (B, in_channels, H, W) float with H and W multiples of 16, or ``K``
                not (B, 3, 3).
        """
        if not torch.jit.is_scripting() and checks_enabled():
            check_model_input(x, self.in_channels, self.downsample, type(self).__name__)
            if self.cues.reads_K:
                check_intrinsics(K, x.shape[0])
        _, f2, f3, _, f5 = self.features(self.cues.append(x, K))
        u = self.up1(f5)
        u = self.fuse1(torch.cat([u, f3], dim=1) if self.skip else u)
        u = self.up2(u)
        u = self.fuse2(torch.cat([u, f2], dim=1) if self.skip else u)
        return self.cues.anchor(self.head(self.cues.prior(self.shuffle(self.score(u)), K)), K)

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(model)``."""
        return (
            f"inputs={self.inputs!r}, widths={self.widths}, decoder_widths={self.decoder_widths}, skip={self.skip}, "
            f"separable={self.separable}, depth_range_m=({self.min_depth_m}, {self.max_depth_m})"
        )
