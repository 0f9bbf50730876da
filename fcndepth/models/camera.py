"""Camera-aware input channels: where each pixel looks, computed from the intrinsics K.

A fully convolutional network with a receptive field of a few dozen pixels cannot tell how far below the
horizon a pixel lies, which on a road is most of what its depth is. Appending per-pixel ray coordinates to
the input (the idea of CAM-Convs, Fácil et al., CVPR 2019) gives every layer that position, expressed through
K so that a network trained at one focal length reads another camera's frames correctly:

- ``ray_x = (u - c_x) / f_x`` and ``ray_y = (v - c_y) / f_y``: the normalised image coordinates of the pixel
  centre (u, v integer pixel indices, as in KITTI's K);
- ``ground``: the depth of a level ground plane ``camera_height_m`` below the camera,
  ``z = camera_height_m / ray_y`` for rays below the horizon, as a share of the log depth range
  ``(log z - log min_depth_m) / (log max_depth_m - log min_depth_m)`` clipped to [0, 1] (1 above the horizon).
  It is a feature, not an answer: the network learns where the road is not flat or not there.

:func:`ground_prior_score` turns the same flat-ground depth (capped at ``far_m`` at and above the horizon) into
the score the depth head maps to it, so that a network can predict a residual over the flat road: at
initialisation (last layer near zero) it then predicts the flat road, and training only has to learn where the
world is not a flat road.

:func:`street_depth` adds the walls of a street canyon to that road: two vertical planes ``street_half_width_m``
to the left and right of the camera, parallel to the optical axis, meet the ray ``ray_x`` at
``z = street_half_width_m / |ray_x|``, and the prior takes the nearer of road and walls. Above the horizon a flat
road says "far" everywhere, while a real street is lined with façades, trees and parked cars a few metres to the
side; the canyon says so, and training learns where there is no wall.

Where no K is given (an exported graph's single input, a benchmark) the KITTI-like default of
:func:`kitti_like_intrinsics` is used.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError

CAMERA_CHANNELS = 3


def kitti_like_intrinsics(height: int, width: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Return a (3, 3) K for an (height, width) frame: f = 0.58·width, principal point at the centre."""
    f = 0.58 * width  # KITTI's left colour camera: f ≈ 721 px over a 1242 px wide frame
    return torch.tensor([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]], dtype=dtype)


def _intrinsics(K: torch.Tensor | None, batch: int, height: int, width: int, device: torch.device) -> torch.Tensor:
    """Return ``K`` (or the KITTI-like default for every image) as float32 (B, 3, 3) on ``device``."""
    if K is None:
        K = kitti_like_intrinsics(height, width, torch.float32).expand(batch, 3, 3)
    return K.to(device=device, dtype=torch.float32)


def _plane_depth(ray: torch.Tensor, distance_m: float, far_m: float) -> torch.Tensor:
    """Return the depth where rays meet a plane ``distance_m`` away along their coordinate ``ray``, capped at ``far_m``.

    A ray whose normalised coordinate towards the plane is ``ray`` (``ray_y`` for the ground below, ``|ray_x|`` for
    a wall to the side) meets it at ``z = distance_m / ray``; rays that never meet it, or meet it beyond ``far_m``,
    take ``far_m``.
    """
    return distance_m / ray.clamp_min(distance_m / far_m)


def _log_share(depth_m: torch.Tensor, min_depth_m: float, max_depth_m: float) -> torch.Tensor:
    """Return ``depth_m`` as a share of the log depth range, unclamped."""
    return _share_of_log_depth(torch.log(depth_m), min_depth_m, max_depth_m)


def _share_of_log_depth(log_depth: torch.Tensor, min_depth_m: float, max_depth_m: float) -> torch.Tensor:
    """Return the log depth ``log_depth`` as a share of the log depth range, unclamped."""
    log_min, log_range = math.log(min_depth_m), math.log(max_depth_m) - math.log(min_depth_m)
    return (log_depth - log_min) / log_range


def log_depth_score(log_depth: torch.Tensor, min_depth_m: float, max_depth_m: float) -> torch.Tensor:
    """Return the score :class:`~fcndepth.models.layers.LogDepthHead` maps to the log depth ``log_depth``.

    ``sigmoid(z) = (log d - log min_depth_m) / (log max_depth_m - log min_depth_m)``, with the share kept inside
    [1e-4, 1 - 1e-4] so that ``z`` stays finite. TorchScript-compatible.
    """
    share = _share_of_log_depth(log_depth, min_depth_m, max_depth_m).clamp(1e-4, 1.0 - 1e-4)
    return torch.log(share) - torch.log1p(-share)


def camera_channels(
    K: torch.Tensor | None,
    batch: int,
    height: int,
    width: int,
    camera_height_m: float,
    min_depth_m: float,
    max_depth_m: float,
    dtype: torch.dtype,
    device: torch.device,
) -> torch.Tensor:
    """Return the (B, 3, H, W) channels ``ray_x``, ``ray_y``, ``ground`` for intrinsics ``K`` (B, 3, 3).

    ``K`` None takes :func:`kitti_like_intrinsics` for every image. The values are computed in float32
    and returned in ``dtype`` on ``device``. It compiles with TorchScript, so it does not check ``K``: see
    :func:`check_intrinsics`.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        >>> c = camera_channels(K, 1, 4, 5, 1.0, 0.5, 200.0, torch.float32, torch.device("cpu"))
        >>> round(c[0, 1, 3, 0].item(), 6)  # ray_y of the bottom row: (3 - 1) / 10
        0.2
    """
    K = _intrinsics(K, batch, height, width, device)
    fx, fy = K[:, 0, 0].view(-1, 1, 1), K[:, 1, 1].view(-1, 1, 1)
    cx, cy = K[:, 0, 2].view(-1, 1, 1), K[:, 1, 2].view(-1, 1, 1)
    u = torch.arange(width, dtype=torch.float32, device=K.device).view(1, 1, width)
    v = torch.arange(height, dtype=torch.float32, device=K.device).view(1, height, 1)
    ray_x = ((u - cx) / fx).expand(-1, height, -1)
    ray_y = ((v - cy) / fy).expand(-1, -1, width)
    # Rays at or above the horizon never meet the ground: they take the far end of the range.
    ground = _log_share(_plane_depth(ray_y, camera_height_m, max_depth_m), min_depth_m, max_depth_m).clamp(0.0, 1.0)
    return torch.stack([ray_x, ray_y, ground], dim=1).to(dtype)


def street_depth(
    K: torch.Tensor | None,
    batch: int,
    height: int,
    width: int,
    camera_height_m: float,
    far_m: float,
    street_half_width_m: float,
    device: torch.device,
    row_offset: float = 0.0,
) -> torch.Tensor:
    """Return the (B, 1, H, W) float32 depth in metres of a flat road with optional street walls, capped at ``far_m``.

    The road lies ``camera_height_m`` below a level camera: ``z = camera_height_m / ray_y`` below the horizon.
    With ``street_half_width_m > 0`` two vertical walls stand that far to either side of the camera, parallel to
    the optical axis (``z = street_half_width_m / |ray_x|``), and each pixel takes the nearer surface; 0 means
    road only. Rays that meet neither within ``far_m`` take ``far_m``. ``row_offset`` casts each pixel's ray that
    many rows below its centre (-0.5: through its top edge). TorchScript-compatible, like :func:`camera_channels`.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        >>> d = street_depth(K, 1, 4, 5, 2.0, 50.0, 3.0, torch.device("cpu"))
        >>> [round(float(z), 2) for z in d[0, 0, 3]]  # bottom row: road at 10 m, walls at 3 m / 0.2 = 15 m
        [10.0, 10.0, 10.0, 10.0, 10.0]
        >>> [round(float(z), 2) for z in d[0, 0, 0]]  # above the horizon: walls at 15 / 30 m, far in the middle
        [15.0, 30.0, 50.0, 30.0, 15.0]
    """
    K = _intrinsics(K, batch, height, width, device)
    fx, cx = K[:, 0, 0].view(-1, 1, 1, 1), K[:, 0, 2].view(-1, 1, 1, 1)
    fy, cy = K[:, 1, 1].view(-1, 1, 1, 1), K[:, 1, 2].view(-1, 1, 1, 1)
    v = torch.arange(height, dtype=torch.float32, device=K.device).view(1, 1, height, 1) + row_offset
    depth = _plane_depth((v - cy) / fy, camera_height_m, far_m).expand(-1, -1, -1, width)
    if street_half_width_m > 0:
        u = torch.arange(width, dtype=torch.float32, device=K.device).view(1, 1, 1, width)
        walls = _plane_depth(((u - cx) / fx).abs(), street_half_width_m, far_m)
        depth = torch.minimum(depth, walls.expand(-1, -1, height, -1))
    return depth


def tilted_road_depth(K: torch.Tensor | None, tilt: torch.Tensor, height: int, width: int, camera_height_m: float,
                      far_m: float, row_offset: float = 0.0) -> torch.Tensor:
    """Return the (B, 1, H, W) float32 depth of a road ``camera_height_m`` below a tilted camera, capped at ``far_m``.

    ``tilt`` (B, 2) is ``(a, b)``: the road's downward normal in camera coordinates (x right, y down, z forward)
    is ``(a, 1, b) / sqrt(1 + a² + b²)``, so ``a`` rolls the horizon (a > 0: the road rises to the left of the
    image) and ``b`` pitches it (b > 0: the camera looks down, the horizon moves up by about ``fy · b`` rows). A
    pixel's ray ``((u - c_x) / f_x, (v - c_y) / f_y, 1)`` meets the road at ``z = camera_height_m / (n · ray)``.
    ``tilt = 0`` gives :func:`street_depth`'s level road exactly, ``row_offset`` included. Differentiable in
    ``tilt``; TorchScript-compatible.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        >>> level = tilted_road_depth(K, torch.zeros(1, 2), 4, 5, 2.0, 50.0)
        >>> [round(float(z), 2) for z in level[0, 0, :, 0]]  # rows 0-3: far above the horizon, then 20 m, 10 m
        [50.0, 50.0, 20.0, 10.0]
        >>> down = tilted_road_depth(K, torch.tensor([[0.0, 0.1]]), 4, 5, 2.0, 50.0)
        >>> round(float(down[0, 0, 1, 0]), 2)  # the horizon's row now sees the road at 2 / (0.1 / sqrt(1.01))
        20.1
    """
    K = _intrinsics(K, tilt.shape[0], height, width, tilt.device)
    fx, cx = K[:, 0, 0].view(-1, 1, 1, 1), K[:, 0, 2].view(-1, 1, 1, 1)
    fy, cy = K[:, 1, 1].view(-1, 1, 1, 1), K[:, 1, 2].view(-1, 1, 1, 1)
    u = torch.arange(width, dtype=torch.float32, device=K.device).view(1, 1, 1, width)
    v = torch.arange(height, dtype=torch.float32, device=K.device).view(1, 1, height, 1) + row_offset
    a, b = tilt[:, 0].float().view(-1, 1, 1, 1), tilt[:, 1].float().view(-1, 1, 1, 1)
    ray = (a * (u - cx) / fx + (v - cy) / fy + b) * torch.rsqrt(1.0 + a * a + b * b)
    return _plane_depth(ray, camera_height_m, far_m)


def ground_prior_score(
    K: torch.Tensor | None,
    batch: int,
    height: int,
    width: int,
    camera_height_m: float,
    far_m: float,
    min_depth_m: float,
    max_depth_m: float,
    device: torch.device,
    street_half_width_m: float = 0.0,
) -> torch.Tensor:
    """Return the (B, 1, H, W) float32 head score of the :func:`street_depth` prior (road, optional walls).

    The score ``z`` is the one :class:`~fcndepth.models.layers.LogDepthHead` maps to that depth
    (:func:`log_depth_score`). TorchScript-compatible, like :func:`camera_channels`.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        >>> z = ground_prior_score(K, 1, 4, 5, 2.0, 50.0, 1.0, 100.0, torch.device("cpu"))
        >>> round(float(torch.sigmoid(z[0, 0, 3, 0])), 4)  # row 3: 2 m / 0.2 = 10 m, log 10 / log 100
        0.5
    """
    depth = street_depth(K, batch, height, width, camera_height_m, far_m, street_half_width_m, device)
    return log_depth_score(torch.log(depth), min_depth_m, max_depth_m)


def anchor_band(height: int, width: int) -> tuple[int, int, int]:
    """Return ``(first_row, first_col, end_col)`` of the road-anchor band of an ``height`` × ``width`` map.

    The band is the bottom eighth of the rows (about 5-8 m ahead of a car camera at 1.65 m with KITTI's K) and
    the middle 40 % of the columns (the car's own lane), each rounded half up; integer arithmetic, so that it
    compiles under TorchScript.
    """
    first_row = height - max(1, (height + 4) // 8)
    first_col, end_col = (3 * width + 5) // 10, (7 * width + 5) // 10
    return first_row, first_col, max(end_col, first_col + 1)


def anchor_to_road(depth: torch.Tensor, K: torch.Tensor | None, camera_height_m: float, min_depth_m: float,
                   max_depth_m: float) -> torch.Tensor:
    """Return ``depth`` (B, 1, H, W) rescaled per image so that the road just ahead is the flat road's.

    A monocular network knows depth only up to a scale that it has to guess from appearance, and a guess
    learnt on rendered frames drifts on real ones. A car camera knows its height, and the road a few metres
    ahead is a flat plane that height below it: the scale is fixed by requiring the median of
    ``log(depth / road)`` over :func:`anchor_band` (the bottom rows, middle columns) to be zero, ``road``
    being the flat road of K and ``camera_height_m``. The median keeps a car stopped close ahead, covering
    part of the band, from moving the scale. The result is clamped to ``[min_depth_m, max_depth_m]``.
    TorchScript-compatible.

    Example:
        >>> K = torch.tensor([[[10.0, 0, 2], [0, 10.0, 1], [0, 0, 1]]])
        >>> road = street_depth(K, 1, 8, 5, 2.0, 50.0, 0.0, torch.device("cpu"))
        >>> out = anchor_to_road(road * 3.0, K, 2.0, 0.1, 100.0)   # three times too far everywhere
        >>> round(float(out[0, 0, 7, 2] / road[0, 0, 7, 2]), 4)
        1.0
    """
    b, _, h, w = depth.shape
    road = street_depth(K, b, h, w, camera_height_m, max_depth_m, 0.0, depth.device)
    r0, c0, c1 = anchor_band(h, w)
    log_ratio = torch.log(depth[:, :, r0:, c0:c1].float()) - torch.log(road[:, :, r0:, c0:c1])
    shift = log_ratio.flatten(1).median(dim=1).values.view(-1, 1, 1, 1)
    return (depth * torch.exp(-shift).to(depth.dtype)).clamp(min_depth_m, max_depth_m)


def check_intrinsics(K: torch.Tensor | None, batch: int) -> None:
    """Raise ShapeError unless ``K`` is None or a (batch, 3, 3) float tensor with positive focal lengths."""
    if K is None:
        return
    check_shape(K, [batch, 3, 3], "K")
    if not K.is_floating_point() or not bool((K[:, 0, 0] > 0).all() and (K[:, 1, 1] > 0).all()):
        raise ShapeError(f"K: expected float intrinsics with positive f_x and f_y, got {K.dtype} "
                         f"{K[:, :2, :2].tolist()}")


class CameraCues(nn.Module):
    """The camera-aware options of a zoo network, in one place: input channels, flat-road residual, road anchor.

    A network holds one (``net.cues``) and calls :meth:`append` on its input, :meth:`prior` on its last score and
    :meth:`anchor` on its depth; each is the identity where its option is off. It has no parameters or buffers, so
    a network's state-dict keys do not change, and it compiles with TorchScript.

    The arguments are the networks' own ``model.*`` options, under the same names.

    Args:
        min_depth_m, max_depth_m: the network's depth range (the head's).
        camera_channels: append the three channels of :func:`camera_channels` (``ray_x``, ``ray_y``, ``ground``).
        camera_height_m: the height of the ground plane below the camera, for the channels, the prior and the
            anchor.
        ground_prior: add :func:`ground_prior_score` to the last score, so that the untrained network predicts
            the flat road (with ``street_half_width_m``, the street canyon).
        ground_prior_far_m: the prior's depth at and above the horizon.
        street_half_width_m: walls this far to either side of the camera in the prior; 0 keeps the road alone.
        road_anchor: rescale each map so that the road just ahead lies at the flat road's depth
            (:func:`anchor_to_road`).

    Raises:
        ConfigError: on a height <= 0, a negative or non-finite wall distance, or a prior's far depth outside
            the depth range (the messages name the ``model.*`` option).
    """

    def __init__(self, min_depth_m: float, max_depth_m: float, camera_channels: bool = False,
                 camera_height_m: float = 1.65, ground_prior: bool = False, ground_prior_far_m: float = 80.0,
                 street_half_width_m: float = 0.0, road_anchor: bool = False) -> None:
        super().__init__()
        self.min_depth_m, self.max_depth_m = float(min_depth_m), float(max_depth_m)
        self.camera_channels = bool(camera_channels)
        self.camera_height_m = float(camera_height_m)
        self.ground_prior = bool(ground_prior)
        self.ground_prior_far_m = float(ground_prior_far_m)
        self.street_half_width_m = float(street_half_width_m)
        self.road_anchor = bool(road_anchor)
        if not self.camera_height_m > 0:
            raise ConfigError(f"model.camera_height_m must be > 0, got {camera_height_m}")
        if not (self.street_half_width_m >= 0 and math.isfinite(self.street_half_width_m)):
            raise ConfigError(f"model.street_half_width_m must be a distance >= 0 (0: no walls), "
                              f"got {street_half_width_m}")
        if self.ground_prior and not self.min_depth_m < self.ground_prior_far_m < self.max_depth_m:
            raise ConfigError(f"model.ground_prior_far_m must lie inside the depth range ({self.min_depth_m}, "
                              f"{self.max_depth_m}), got {ground_prior_far_m}")
        # Plain attributes rather than properties, so that TorchScript reads them as constants of the module.
        self.extra_channels = CAMERA_CHANNELS if self.camera_channels else 0
        self.reads_K = self.camera_channels or self.ground_prior or self.road_anchor

    def append(self, x: torch.Tensor, K: torch.Tensor | None) -> torch.Tensor:
        """Return ``x`` (B, C, H, W) with the camera channels appended (C + 3), or ``x`` itself without them."""
        if not self.camera_channels:
            return x
        cam = camera_channels(K, x.shape[0], x.shape[2], x.shape[3], self.camera_height_m, self.min_depth_m,
                              self.max_depth_m, dtype=x.dtype, device=x.device)
        return torch.cat([x, cam], dim=1)

    def prior(self, score: torch.Tensor, K: torch.Tensor | None) -> torch.Tensor:
        """Return the (B, 1, H, W) score plus the flat-road (or canyon) prior's, in float32; ``score`` without it."""
        if not self.ground_prior:
            return score
        return score.float() + ground_prior_score(K, score.shape[0], score.shape[2], score.shape[3],
                                                  self.camera_height_m, self.ground_prior_far_m,
                                                  self.min_depth_m, self.max_depth_m,
                                                  device=score.device, street_half_width_m=self.street_half_width_m)

    def anchor(self, depth: torch.Tensor, K: torch.Tensor | None) -> torch.Tensor:
        """Return ``depth`` anchored to the road with ``road_anchor``, else ``depth`` itself."""
        if not self.road_anchor:
            return depth
        return anchor_to_road(depth, K, self.camera_height_m, self.min_depth_m, self.max_depth_m)

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(model)``."""
        return (f"camera_channels={self.camera_channels}, camera_height_m={self.camera_height_m}, "
                f"ground_prior={self.ground_prior}, ground_prior_far_m={self.ground_prior_far_m}, "
                f"street_half_width_m={self.street_half_width_m}, road_anchor={self.road_anchor}")
