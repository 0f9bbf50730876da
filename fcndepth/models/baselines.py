"""Reference baselines evaluated like any model: the training set's median depth, and a flat road.

A learned model only means something next to these rows: on real KITTI frames the flat-road prior alone
reaches δ<1.25 of about 0.5-0.6, above the paper's figure for its synthetic-trained network. Both satisfy
:class:`~fcndepth.models.protocol.DepthModel`, as the networks do (``trainable = False``, no parameters).
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.utils.data import Dataset
from tqdm import tqdm

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, DataError, ShapeError
from fcndepth.models.camera import street_depth
from fcndepth.models.inputs import input_channels
from fcndepth.models.layers import check_depth_range


def _check_input(x: torch.Tensor, in_channels: int, owner: str) -> None:
    check_shape(x, ["B", in_channels, "H", "W"], f"{owner} input")


class MedianDepth(nn.Module):
    """Predict one depth everywhere: the median of the valid training depths inside the depth range.

    ``fit(dataset)`` computes it; it is stored as the buffer ``median_depth_m`` so that it travels in the
    state_dict (and so in checkpoints). Before fitting (or loading a fitted state_dict) the buffer is NaN
    and ``forward`` raises.

    Args:
        inputs: the input kind it is evaluated with (it ignores the values; the shape is checked).
        min_depth_m: ground truth below this is left out of the median.
        max_depth_m: ground truth above this is left out of the median.

    Shape:
        - Input: (B, C, H, W).
        - Output: (B, 1, H, W) float32, every pixel the median.
    """

    trainable = False

    def __init__(self, inputs: str = "image", min_depth_m: float = 1e-3, max_depth_m: float = 200.0) -> None:
        super().__init__()
        self.inputs = str(inputs)
        self.in_channels = input_channels(self.inputs)
        self.min_depth_m, self.max_depth_m = check_depth_range(min_depth_m, max_depth_m, "median_depth")
        self.register_buffer("median_depth_m", torch.tensor(math.nan, dtype=torch.float32))

    @property
    def fitted(self) -> bool:
        """Return True once the median is known (fitted or loaded)."""
        return bool(torch.isfinite(self.median_depth_m))

    def fit(self, dataset: Dataset) -> None:
        """Set ``median_depth_m`` to the median (numpy's definition) of every valid in-range depth in ``dataset``.

        Args:
            dataset: items are dicts with ``depth`` (1, H, W) metres and ``valid`` (1, H, W) bool.

        Raises:
            DataError: if an item lacks ``depth``/``valid`` or the dataset has no valid in-range depth.
        """
        values = []
        for i in tqdm(range(len(dataset)), desc="median_depth: fit", unit="frame", leave=False):
            item = dataset[i]
            if "depth" not in item or "valid" not in item:
                raise DataError(f"median_depth.fit: item {i} has no 'depth'/'valid' (keys: {sorted(item)})")
            depth = torch.as_tensor(item["depth"], dtype=torch.float32)
            keep = torch.as_tensor(item["valid"], dtype=torch.bool) & (depth >= self.min_depth_m)
            keep &= depth <= self.max_depth_m
            values.append(depth[keep])
        flat = torch.cat(values) if values else torch.empty(0)
        if flat.numel() == 0:
            raise DataError(
                f"median_depth.fit: no valid depth in [{self.min_depth_m}, {self.max_depth_m}] m "
                f"in {len(dataset)} training items"
            )
        n = flat.numel()
        lower = flat.kthvalue((n + 1) // 2).values.double()
        upper = flat.kthvalue(n // 2 + 1).values.double()
        self.median_depth_m.fill_(float((lower + upper) / 2))

    def forward(self, x: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """Return (B, 1, H, W) filled with the fitted median depth; ``K`` is ignored.

        Raises:
            ConfigError: if the model has not been fitted.
            ShapeError: if ``x`` is not (B, in_channels, H, W).
        """
        _check_input(x, self.in_channels, "median_depth")
        if not self.fitted:
            raise ConfigError(
                "median_depth: not fitted; call model.fit(train_dataset) or load a fitted state_dict first"
            )
        b, _, h, w = x.shape
        return self.median_depth_m.to(device=x.device).expand(b, 1, h, w).clone()


class GroundPlane(nn.Module):
    """Predict the depth a flat road (optionally between street walls) would have at each pixel, for a level camera.

    A road point seen at image row ``v`` (pixel centres at integer coordinates, as in the intrinsics) lies
    ``camera_height_m`` below the optical centre, so its camera-z depth is ``f_y · h / (v − c_y)``. Rows at
    or above the horizon (``v ≤ c_y``) and depths beyond ``max_depth_m`` get ``max_depth_m``; the result is
    clamped to ``[min_depth_m, max_depth_m]``. The camera is assumed level (pitch and roll zero) and the
    intrinsics must be those of the input's resolution.

    With ``street_half_width_m > 0`` it is a street canyon (the ``street_canyon`` reference): two vertical walls
    that far to the left and right of the camera, parallel to the optical axis, and each pixel takes the nearer of
    road and wall (:func:`fcndepth.models.camera.street_depth`).

    Args:
        camera_height_m: height of the optical centre above the road (KITTI: 1.65 m).
        street_half_width_m: distance of the two street walls to either side of the camera; 0: road only.
        inputs: the input kind it is evaluated with (values ignored, shape checked).
        min_depth_m: nearest depth output.
        max_depth_m: the far cap, used at and above the horizon.

    Shape:
        - Input: x (B, C, H, W); K (B, 3, 3) intrinsics in pixels.
        - Output: (B, 1, H, W) float32 metres.
    """

    trainable = False

    def __init__(
        self,
        camera_height_m: float = 1.65,
        inputs: str = "image",
        min_depth_m: float = 1e-3,
        max_depth_m: float = 200.0,
        street_half_width_m: float = 0.0,
    ) -> None:
        super().__init__()
        self.camera_height_m = float(camera_height_m)
        if not (self.camera_height_m > 0 and math.isfinite(self.camera_height_m)):
            raise ConfigError(f"ground_plane.camera_height_m: expected a positive height, got {camera_height_m}")
        self.street_half_width_m = float(street_half_width_m)
        if not (self.street_half_width_m >= 0 and math.isfinite(self.street_half_width_m)):
            raise ConfigError(f"ground_plane.street_half_width_m: expected a distance >= 0 (0: no walls), "
                              f"got {street_half_width_m}")
        self.inputs = str(inputs)
        self.in_channels = input_channels(self.inputs)
        self.min_depth_m, self.max_depth_m = check_depth_range(min_depth_m, max_depth_m, "ground_plane")

    def forward(self, x: torch.Tensor, K: torch.Tensor | None = None) -> torch.Tensor:
        """Return (B, 1, H, W) flat-road depth in metres for the intrinsics ``K``.

        Raises:
            ShapeError: if ``x`` is not (B, in_channels, H, W), ``K`` is missing or not (B, 3, 3), or its
                focal length is not positive.
        """
        _check_input(x, self.in_channels, "ground_plane")
        if K is None:
            raise ShapeError("ground_plane: needs the intrinsics K (B, 3, 3); the batch provided none")
        check_shape(K, [x.shape[0], 3, 3], "ground_plane K")
        b, _, h, w = x.shape
        focal = K[:, :2, :2].diagonal(dim1=1, dim2=2)
        if not bool((focal > 0).all()):
            raise ShapeError(f"ground_plane K: focal lengths f_x, f_y must be positive, got {focal.tolist()}")
        depth = street_depth(K, b, h, w, self.camera_height_m, self.max_depth_m, self.street_half_width_m, x.device)
        return depth.clamp(self.min_depth_m, self.max_depth_m).contiguous()
