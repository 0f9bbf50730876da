"""The paper's fully convolutional depth network (Mancini et al., IROS 2016) and its variants.

Encoder (:class:`~fcndepth.models.layers.Encoder`, shared with the rest of the zoo): five 3×3 convolutions
with stride 2 at layers 1, 2, 3 and 5 (×16 down), ReLU after each, no pooling. Decoder: three transposed
convolutions up ×2, ×2, ×4 (ReLU after the first two); the last one gives one score per pixel that
:class:`~fcndepth.models.layers.LogDepthHead` turns into metres.

The paper's figure with the layer widths is lost, so the widths are our choice: the default
``widths = (64, 128, 256, 256, 512)`` with decoder widths ``(256, 128)`` costs about 10 GFLOP at 192×640
(image+flow); DESIGN.md measured a 12.1 GFLOP network of these encoder widths at about 11 ms a frame under
bf16 channels_last on the project's CPUs, inside the paper's real-time budget. The decoder widths equal the
encoder widths at the same resolution (layer 3 at 1/8, layer 2 at 1/4), so the ``skip`` variant
concatenates encoder and decoder features of equal width.
docs/models.md lists every variant in conf/model/ with its cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from fcndepth.errors import ConfigError
from fcndepth.models.camera import CameraCues, check_intrinsics
from fcndepth.models.inputs import input_channels
from fcndepth.models.layers import (
    Encoder,
    LogDepthHead,
    check_depth_range,
    check_model_input,
    checks_enabled,
    norm_layer,
    positive_ints,
    upconv,
)
from fcndepth.models.vertical import INITIAL_GROUND_LOGIT, VerticalWorld

# The largest tilt of the road the head can give (each of its two components): 0.1 is 5.7 degrees of pitch or roll.
MAX_TILT = 0.1


class DepthFCN(Encoder):
    """Return metric depth from an RGB frame, optionally with the optical flow to the previous frame.

    The encoder stages ``enc1`` … ``enc5`` are :class:`~fcndepth.models.layers.Encoder`'s; the decoder is
    ``up1``, ``up2``, ``up3`` and ``head``.

    Args:
        inputs: ``"image"`` (3 channels) or ``"image+flow"`` (5 channels: RGB then normalised u, v).
        widths: output channels of the five encoder convolutions.
        decoder_widths: output channels of the first two transposed convolutions (the third outputs the
            depth score); ``None`` takes the encoder widths at the same resolution, ``(widths[2], widths[1])``.
        skip: concatenate the encoder features at 1/8 and 1/4 resolution into the decoder (the variant
            the paper tried and dropped for speed).
        camera_channels: append the three camera-aware channels of :mod:`fcndepth.models.camera` (ray
            coordinates from ``K`` and the depth of a level ground plane) to the input, so that the network
            knows where each pixel looks; ``forward`` then reads ``K`` (a KITTI-like default without it).
        camera_height_m: the height of the ground plane below the camera in the ``ground`` channel and the
            prior.
        ground_prior: predict a residual over the flat road (:func:`fcndepth.models.camera.ground_prior_score`
            added to the last layer's score), so that the untrained network predicts the flat road; reads ``K``.
        ground_prior_far_m: the prior's depth at and above the horizon.
        street_half_width_m: with ``ground_prior``, the prior is a street canyon: walls this far to either side
            of the camera (:func:`fcndepth.models.camera.street_depth`); 0 keeps the flat road alone.
        road_anchor: rescale each predicted map so that the road just ahead of the camera (the bottom rows,
            middle columns) lies at the flat road's depth (:func:`fcndepth.models.camera.anchor_to_road`):
            the camera height fixes the scale instead of appearance; reads ``K``. For car cameras: a drone's
            view of the ground is not a road ``camera_height_m`` below it.
        min_depth_m: nearest depth the network can output.
        max_depth_m: farthest depth the network can output.
        norm: normalisation after each convolution but the last: ``"none"`` (the paper's network), ``"batch"``,
            ``"instance"`` (per image) or ``"ibn"`` (IBN-Net: half the channels per image in the first three
            encoder stages, batch normalisation elsewhere; :func:`fcndepth.models.layers.norm_layer`).
        style_aug: ``"none"`` (the paper's), ``"mixstyle"`` or ``"dsu"``: while training, perturb the feature
            statistics after the first three encoder stages (:class:`~fcndepth.models.layers.StyleAugment`), so
            that depth cannot hang on the rendered images' own contrast and colour; no weights, and evaluation
            is untouched.
        style_aug_p: the probability that each of those stages perturbs a training batch.
        vertical_world: predict depth through the vertical world (:mod:`fcndepth.models.vertical`): the last
            layer gives a residual score and the logit of "this pixel takes the flat road's depth (or far, above
            the horizon)"; every other pixel takes the depth of the first such pixel below it in its column. The
            trainer supervises the logit with the renderer's classes. Replaces ``ground_prior``; reads ``K``; for
            car cameras, like ``road_anchor``.
        vertical_residual: with ``vertical_world``, add the residual score to the vertical world's; False leaves
            depth to the ground mask and the geometry alone.
        vertical_tilt: with ``vertical_world``, tilt its road by the camera's roll and pitch as the network reads
            them: a linear layer on the mean of the bottleneck features gives the road's tilt
            (:func:`fcndepth.models.camera.tilted_road_depth`, at most :data:`MAX_TILT` each way, zero, the level
            road, at initialisation). False: the road is level, as a KITTI camera's nearly is.
        vertical_contact: with ``vertical_world``, where an upright pixel meets the road: ``"centre"``, at the
            centre of the first ground pixel below it; ``"edge"``, at that pixel's top edge
            (:class:`~fcndepth.models.vertical.VerticalWorld`).
        vertical_sky: with ``vertical_world``, a third score, the sky's logit: the ground logit then means ground
            alone, its scan stops where the road lies beyond ``ground_prior_far_m``, and each pixel takes that far
            depth with its own sky probability, so that a wall the network is unsure of does not fade to the far
            depth with its height (:class:`~fcndepth.models.vertical.VerticalWorld`'s ``sky``).

    The camera options live in ``self.cues`` (:class:`~fcndepth.models.camera.CameraCues`, shared with
    :class:`~fcndepth.models.fast.FastDepthFCN`).

    Raises:
        ConfigError: on an unknown input kind, a width list of the wrong length or non-positive widths,
            or an empty depth range.

    Shape:
        - Input: (B, C, H, W) with C = 3 or 5 and H, W multiples of 16; ``K`` (B, 3, 3) or None.
        - Output: (B, 1, H, W) float32 depth in metres, inside (min_depth_m, max_depth_m).

    Example:
        >>> net = DepthFCN(inputs="image+flow", widths=(8, 8, 16, 16, 32))
        >>> net(torch.rand(2, 5, 32, 64)).shape
        torch.Size([2, 1, 32, 64])
    """

    trainable = True

    def __init__(
        self,
        inputs: str = "image+flow",
        widths: Sequence[int] = (64, 128, 256, 256, 512),
        decoder_widths: Sequence[int] | None = None,
        skip: bool = False,
        min_depth_m: float = 0.5,
        max_depth_m: float = 200.0,
        camera_channels: bool = False,
        camera_height_m: float = 1.65,
        ground_prior: bool = False,
        ground_prior_far_m: float = 80.0,
        street_half_width_m: float = 0.0,
        road_anchor: bool = False,
        norm: str = "none",
        style_aug: str = "none",
        style_aug_p: float = 0.5,
        vertical_world: bool = False,
        vertical_residual: bool = True,
        vertical_tilt: bool = False,
        vertical_contact: str = "centre",
        vertical_sky: bool = False,
    ) -> None:
        if vertical_world and ground_prior:
            raise ConfigError("model.vertical_world replaces model.ground_prior: set ground_prior: false")
        if vertical_tilt and not vertical_world:
            raise ConfigError("model.vertical_tilt tilts the vertical world's road: set model.vertical_world: true")
        if vertical_sky and not vertical_world:
            raise ConfigError("model.vertical_sky is a score of the vertical world: set model.vertical_world: true")
        in_channels = input_channels(str(inputs))
        min_depth_m, max_depth_m = check_depth_range(min_depth_m, max_depth_m, "model")
        cues = CameraCues(min_depth_m, max_depth_m, camera_channels, camera_height_m, ground_prior,
                          ground_prior_far_m, street_half_width_m, road_anchor)
        super().__init__(in_channels + cues.extra_channels, widths, norm=norm, style_aug=style_aug,
                         style_aug_p=style_aug_p)
        self.cues = cues
        self.inputs = str(inputs)
        self.in_channels = in_channels
        self.widths = self.num_ch_enc
        if decoder_widths is None:
            decoder_widths = (self.widths[2], self.widths[1])
        self.decoder_widths = positive_ints(decoder_widths, 2, "model.decoder_widths")
        self.skip = bool(skip)
        self.min_depth_m, self.max_depth_m = min_depth_m, max_depth_m

        d1, d2 = self.decoder_widths
        extra3, extra2 = (self.widths[2], self.widths[1]) if self.skip else (0, 0)
        self.up1 = nn.Sequential(upconv(self.widths[4], d1, 2), *norm_layer(self.norm, d1, False),
                                 nn.ReLU(inplace=True))
        self.up2 = nn.Sequential(upconv(d1 + extra3, d2, 2), *norm_layer(self.norm, d2, False),
                                 nn.ReLU(inplace=True))
        self.vertical_world = bool(vertical_world)
        self.vertical_sky = bool(vertical_sky)
        self.up3 = upconv(d2 + extra2, (3 if self.vertical_sky else 2) if self.vertical_world else 1, 4)
        self.vertical = VerticalWorld(self.min_depth_m, self.max_depth_m, camera_height_m, ground_prior_far_m,
                                      residual=vertical_residual, contact=vertical_contact, sky=self.vertical_sky)
        # The road's tilt (roll and pitch of the camera over it) from the bottleneck's mean, zero at initialisation.
        self.vertical_tilt, self.max_tilt = bool(vertical_tilt), MAX_TILT
        self.last_tilt: torch.Tensor | None = None
        self.tilt = nn.Linear(self.widths[4], 2) if self.vertical_tilt else nn.Identity()
        if isinstance(self.tilt, nn.Linear):
            nn.init.zeros_(self.tilt.weight)
            nn.init.zeros_(self.tilt.bias)
        self.head = LogDepthHead(self.min_depth_m, self.max_depth_m)
        # Zero bias and small weights in the last layer: the untrained net predicts about the geometric
        # mean of the range everywhere instead of saturating the sigmoid at one end (the flat road with a
        # prior, nearly the flat road in the vertical world, whose ground logit starts high).
        nn.init.zeros_(self.up3.bias)
        nn.init.normal_(self.up3.weight, std=1e-3)
        if self.vertical_world:
            with torch.no_grad():
                self.up3.bias[1] = INITIAL_GROUND_LOGIT
                if self.vertical_sky:
                    self.up3.bias[2] = -INITIAL_GROUND_LOGIT  # s = 0.05: the untrained head sees no sky
        self.reads_K = self.cues.reads_K or self.vertical_world

    def forward(self, x: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """Return (B, 1, H, W) depth in metres for the input ``x`` and intrinsics ``K`` (B, 3, 3).

        ``K`` is read only with ``camera_channels``, ``ground_prior`` or ``road_anchor`` (None: the KITTI-like
        default for the input size).

        Raises:
            ShapeError: if ``x`` is not (B, in_channels, H, W) float with H and W multiples of 16, or ``K``
                not (B, 3, 3).
        """
        if not torch.jit.is_scripting():
            self._check(x, K)
        _, f2, f3, _, f5 = self.features(self.cues.append(x, K))
        u1 = self.up1(f5)
        if self.skip:
            u1 = torch.cat([u1, f3], dim=1)
        u2 = self.up2(u1)
        if self.skip:
            u2 = torch.cat([u2, f2], dim=1)
        score = self.up3(u2)
        if self.vertical_tilt:
            tilt = self.max_tilt * torch.tanh(self.tilt(f5.float().mean(dim=(2, 3))))
            if self.training and not torch.jit.is_scripting():
                self.last_tilt = tilt  # for the trainer's tilt term (fcndepth.models.vertical.pop_tilt)
            score = self.vertical(score, K, tilt)
        elif self.vertical_world:
            score = self.vertical(score, K)
        return self.cues.anchor(self.head(self.cues.prior(score, K)), K)

    def _check(self, x: torch.Tensor, K: torch.Tensor | None) -> None:
        if checks_enabled():
            check_model_input(x, self.in_channels, self.downsample, type(self).__name__)
            if self.reads_K:
                check_intrinsics(K, x.shape[0])

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(model)``."""
        return (
            f"inputs={self.inputs!r}, widths={self.widths}, decoder_widths={self.decoder_widths}, skip={self.skip}, "
            f"norm={self.norm!r}, style_aug={self.style.mode!r}, vertical_world={self.vertical_world}, "
            f"vertical_tilt={self.vertical_tilt}, vertical_sky={self.vertical_sky}, "
            f"depth_range_m=({self.min_depth_m}, {self.max_depth_m})"
        )
