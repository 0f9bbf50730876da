"""Training-time changes to whole frame pairs that keep every field of a batch consistent.

- :func:`hflip_pairs` mirrors chosen pairs left to right: both frames, depth, validity, classes, the exact
  flow (its u negated), ``K`` (``c_x -> W - 1 - c_x``) and the relative pose (conjugated by the mirror
  ``diag(-1, 1, 1, 1)``), so the mirrored pair is a pair a mirrored world would have produced. Flow computed
  from the mirrored frames then has its u negated by construction.
- :func:`static_pairs` makes chosen pairs motionless: the previous frame becomes a copy of the current one,
  the exact flow zero, the relative pose the identity and ``has_prev`` False. A flow network trained with
  some of these learns depth from appearance alone where there is no motion, which is what it sees on a
  single frame (``image_prev = image_t``).
- :func:`recolour_pairs` gives chosen pairs another colour world: a random channel order, a hue rotation
  anywhere on the colour circle and a saturation factor, the same for both frames of a pair (so the motion
  between them is unchanged). The virtual city paints its façades, cars and foliage from small palettes; a
  network that reads depth from those colours has learned the city, not the geometry, and real frames have
  other colours. Grey pixels stay grey: brightness and shading, the cues that transfer, are kept.
- :func:`zoom_pairs` crops a random window of chosen pairs and resizes it back to the full size: the pair a
  camera with a longer focal length, pointed a little elsewhere, would have seen from the same place. ``K``
  follows (``f → s·f``, the principal point moves with the window), depth and pose are unchanged, the exact
  flow is multiplied by the zoom. The city renders one focal length and one horizon row; real cameras (and
  KITTI's own crops and resizes) vary both, and a network that reads the camera channels learns them from K.
- :func:`blank_images` hides the appearance of chosen pairs from a flow network: the RGB channels of its input
  become a flat grey of each channel's mean, after the flow has been computed from the real frames, so those
  pairs can be solved only from the motion and the camera cues (modality dropout). Motion transfers from the
  city to real roads and appearance does not yet; a network that may always read the image never has to learn
  depth from motion.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import kornia
import torch
import torch.nn.functional as F

# Fields laid out as (B, C, H, W) that mirror with the image.
IMAGE_FIELDS = ("image_t", "image_prev", "depth", "valid", "flow_gt", "flow_valid", "class_id", "instance_id")


def draw_mask(batch_size: int, p: float, generator: torch.Generator) -> torch.Tensor | None:
    """Return a (B,) bool mask, True with probability ``p``, drawn from ``generator``; None when ``p`` is 0.

    Nothing is drawn for ``p == 0``, so a recipe without the change consumes no random numbers.
    """
    if p <= 0:
        return None
    return torch.rand(batch_size, generator=generator, device=generator.device) < p


def hflip_pairs(batch: Mapping[str, Any], mask: torch.Tensor) -> dict[str, Any]:
    """Return a copy of ``batch`` with the pairs where ``mask`` (B,) is True mirrored left to right."""
    out = dict(batch)
    if not bool(mask.any()):
        return out
    m4 = mask.view(-1, 1, 1, 1)
    for key in IMAGE_FIELDS:
        if key in out and isinstance(out[key], torch.Tensor):
            x = out[key]
            flipped = x.flip(-1)
            if key == "flow_gt":
                flipped = flipped * torch.tensor([-1.0, 1.0], dtype=x.dtype, device=x.device).view(1, 2, 1, 1)
            out[key] = torch.where(m4.to(x.device), flipped, x)
    width = batch["image_t"].shape[-1]
    if "K" in out:
        K = out["K"].clone()
        K[mask, 0, 2] = (width - 1) - K[mask, 0, 2]
        out["K"] = K
    if "T_prev_from_t" in out:
        T = out["T_prev_from_t"]
        S = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=T.dtype, device=T.device))
        out["T_prev_from_t"] = torch.where(mask.view(-1, 1, 1).to(T.device), S @ T @ S, T)
    if "road_tilt" in out:  # the mirror negates the roll
        tilt = out["road_tilt"]
        out["road_tilt"] = torch.where(mask.view(-1, 1).to(tilt.device), tilt * tilt.new_tensor([-1.0, 1.0]), tilt)
    return out


def static_pairs(batch: Mapping[str, Any], mask: torch.Tensor) -> dict[str, Any]:
    """Return a copy of ``batch`` in which the pairs where ``mask`` (B,) is True have no motion."""
    out = dict(batch)
    if not bool(mask.any()):
        return out
    m4 = mask.view(-1, 1, 1, 1)
    out["image_prev"] = torch.where(m4, batch["image_t"], batch["image_prev"])
    if "flow_gt" in out:
        out["flow_gt"] = torch.where(m4, torch.zeros_like(out["flow_gt"]), out["flow_gt"])
    if "flow_valid" in out:
        out["flow_valid"] = torch.where(m4, torch.ones_like(out["flow_valid"]), out["flow_valid"])
    if "T_prev_from_t" in out:
        T = out["T_prev_from_t"]
        eye = torch.eye(4, dtype=T.dtype, device=T.device).expand_as(T)
        out["T_prev_from_t"] = torch.where(mask.view(-1, 1, 1), eye, T)
    if "has_prev" in out and isinstance(out["has_prev"], torch.Tensor):
        out["has_prev"] = out["has_prev"] & ~mask
    return out


# The six orders of the RGB channels.
CHANNEL_ORDERS = torch.tensor([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])
# Saturation factors are drawn uniformly from this range (1 keeps the colours' purity).
SATURATION_RANGE = (0.3, 1.5)


def recolour(images: torch.Tensor, order: torch.Tensor, hue_rad: torch.Tensor,
             saturation: torch.Tensor) -> torch.Tensor:
    """Return (B, 3, H, W) images with channels reordered, hue rotated and saturation scaled, per image.

    Args:
        images: (B, 3, H, W) RGB in [0, 1].
        order: (B, 3) long, the source channel of each output channel.
        hue_rad: (B,) hue rotation in radians, within [-pi, pi].
        saturation: (B,) saturation factor (HSV saturation multiplied, then clipped to [0, 1]).
    """
    index = order.to(images.device).view(-1, 3, 1, 1).expand_as(images)
    out = torch.gather(images, 1, index)
    out = kornia.enhance.adjust_hue(out, hue_rad.to(images))
    return kornia.enhance.adjust_saturation(out, saturation.to(images)).clamp(0.0, 1.0)


def recolour_pairs(batch: Mapping[str, Any], mask: torch.Tensor, generator: torch.Generator) -> dict[str, Any]:
    """Return a copy of ``batch`` in which the pairs where ``mask`` (B,) is True have new colours (:func:`recolour`).

    One channel order, hue rotation and saturation factor is drawn per pair from ``generator`` (uniformly: any
    order, any hue rotation, :data:`SATURATION_RANGE`) and applied to both frames of the pair.
    """
    out = dict(batch)
    if not bool(mask.any()):
        return out
    n, dev = mask.shape[0], generator.device
    order = CHANNEL_ORDERS.to(dev)[torch.randint(len(CHANNEL_ORDERS), (n,), generator=generator, device=dev)]
    hue = (torch.rand(n, generator=generator, device=dev) * 2.0 - 1.0) * torch.pi
    lo, hi = SATURATION_RANGE
    saturation = lo + (hi - lo) * torch.rand(n, generator=generator, device=dev)
    # Only the chosen pairs are recoloured; every pair's parameters are drawn, so the stream does not depend on mask.
    chosen = mask.nonzero(as_tuple=True)[0]
    for key in ("image_t", "image_prev"):
        x = batch[key]
        idx = chosen.to(x.device)
        y = x.clone()
        y[idx] = recolour(x[idx], order[chosen], hue[chosen], saturation[chosen])
        out[key] = y
    return out


# Fields resampled with the nearest source pixel (no blending across depth edges, class or instance borders).
NEAREST_FIELDS = ("depth", "valid", "flow_gt", "flow_valid", "class_id", "instance_id")


def zoom_windows(mask: torch.Tensor, max_zoom: float, generator: torch.Generator,
                 height: int, width: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Return the per-pair zoom ``s`` (B,) and window origin ``x0``, ``y0`` (B,) in source pixels.

    ``s`` is uniform in [1, ``max_zoom``] where ``mask`` is True and 1 elsewhere; the window (``width / s`` ×
    ``height / s`` pixels) lies uniformly inside the frame. Every pair's values are drawn, so the stream
    does not depend on ``mask``.
    """
    n, dev = mask.shape[0], generator.device
    u = torch.rand(3, n, generator=generator, device=dev, dtype=torch.float64)
    m = mask.to(dev)
    s = torch.where(m, 1.0 + (float(max_zoom) - 1.0) * u[0], torch.ones_like(u[0]))
    x0 = u[1] * width * (1.0 - 1.0 / s)
    y0 = u[2] * height * (1.0 - 1.0 / s)
    return s, x0, y0


def zoom_pairs(batch: Mapping[str, Any], mask: torch.Tensor, generator: torch.Generator,
               max_zoom: float) -> dict[str, Any]:
    """Return a copy of ``batch`` in which the pairs where ``mask`` (B,) is True are zoomed in (see module doc).

    The zoomed frame's pixel ``(u', v')`` (integer indices at pixel centres, as in K) shows the source point
    ``u = x0 + (u' + 0.5) / s - 0.5`` (``v`` likewise), so ``f' = s·f`` and ``c' = s·(c − x0 + 0.5) − 0.5``.
    Frames are resampled bilinearly, depth, validity, classes, instances and the exact flow with the nearest
    pixel, and the flow's vectors are multiplied by ``s``. One zoom and window per pair, the same for both of
    its frames, drawn by :func:`zoom_windows`.
    """
    out = dict(batch)
    if not bool(mask.any()):
        return out
    h, w = batch["image_t"].shape[-2:]
    s, x0, y0 = zoom_windows(mask, max_zoom, generator, h, w)
    chosen = mask.nonzero(as_tuple=True)[0]
    s, x0, y0 = s[chosen], x0[chosen], y0[chosen]
    # affine_grid (align_corners=False): source x = x'/s + (2 x0 / W + 1/s - 1) in normalised coordinates.
    theta = torch.zeros(len(chosen), 2, 3, dtype=torch.float64, device=s.device)
    theta[:, 0, 0] = theta[:, 1, 1] = 1.0 / s
    theta[:, 0, 2] = 2.0 * x0 / w + 1.0 / s - 1.0
    theta[:, 1, 2] = 2.0 * y0 / h + 1.0 / s - 1.0
    # One sampling grid serves every field (it depends on the pairs, H and W, not on the channels).
    grid = F.affine_grid(theta.float(), [len(chosen), 1, h, w], align_corners=False)
    for key in IMAGE_FIELDS:
        x = out.get(key)
        if not isinstance(x, torch.Tensor):
            continue
        idx = chosen.to(x.device)
        nearest = key in NEAREST_FIELDS
        zoomed = F.grid_sample(x[idx].float(), grid.to(x.device), mode="nearest" if nearest else "bilinear",
                               padding_mode="border", align_corners=False)
        if key == "flow_gt":
            zoomed = zoomed * s.to(x.device, torch.float32).view(-1, 1, 1, 1)
        y = x.clone()
        y[idx] = zoomed.to(x.dtype)
        out[key] = y
    if "K" in out:
        K = out["K"].clone()
        idx = chosen.to(K.device)
        sk, x0k, y0k = (t.to(K.device, K.dtype) for t in (s, x0, y0))
        K[idx, 0, 0] = K[idx, 0, 0] * sk
        K[idx, 1, 1] = K[idx, 1, 1] * sk
        K[idx, 0, 2] = sk * (K[idx, 0, 2] - x0k + 0.5) - 0.5
        K[idx, 1, 2] = sk * (K[idx, 1, 2] - y0k + 0.5) - 0.5
        out["K"] = K
    return out


def blank_images(x: torch.Tensor, mask: torch.Tensor, image_channels: int = 3) -> torch.Tensor:
    """Return a copy of the network input ``x`` (B, C, H, W) with the first ``image_channels`` channels of the
    rows where ``mask`` (B,) is True replaced by their per-image mean (a flat grey of the image's brightness).

    The other channels (the flow) are unchanged.
    """
    if not bool(mask.any()):
        return x
    image = x[:, :image_channels]
    flat = image.mean(dim=(2, 3), keepdim=True).expand_as(image)
    blanked = torch.where(mask.view(-1, 1, 1, 1).to(x.device), flat, image)
    return torch.cat([blanked, x[:, image_channels:]], dim=1)
