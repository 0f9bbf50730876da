"""The vertical world: depth from a ground mask, the flat road and the camera height (``model.vertical_world``).

A street seen from a car is, to a good approximation, a flat road with upright things standing on it: façades,
walls, parked cars, poles, trunks, people. On such a scene depth needs no appearance beyond *which pixels are
ground*: a ground pixel lies on the flat road of K and the camera height, ``z = camera_height_m / ray_y``, and a
pixel of an upright surface has the depth of the point where that surface meets the road, the first ground pixel
below it in its column (the stixel world of Badino et al., 2009; van Dijk and de Croon, ICCV 2019, found that
trained depth networks read the same cue, the image row of an object's ground contact). Sky and ground both
"take the prior", the road's depth or ``far_m`` at and above the horizon.

With ``p`` the probability that a pixel takes the prior and ``a = ln(road depth)``, the log depth ``L`` of each
column follows, from the bottom row up,

    L[H-1] = a[H-1],        L[y] = p[y] a[y] + (1 - p[y]) L[y+1]

a first-order linear recurrence, differentiable in ``p``. :func:`vertical_world_log_depth` solves it in
ceil(log2 H) vectorised steps (a parallel prefix scan over the affine maps ``x -> p a + (1 - p) x``), not a
Python loop over rows.

With the LiDAR of the 8 shared KITTI frames deciding which pixels are ground (points less than 0.3 m above the
flat road; nearest LiDAR point for the others), this depth scores δ<1.25 0.83, abs_rel 0.14 and si_log 0.04,
against the flat road's 0.60, 0.95 and 0.34 (docs/models.md): the representation holds what the network lacks, if
the network learns where the ground is. :class:`VerticalWorld` is the head that does so: the network's last layer
gives two scores per pixel, a residual over the vertical world's depth (as the flat-road prior's, zero at
initialisation) and the logit of ``p``, which the trainer also supervises with the renderer's classes
(:func:`ground_target`: ground, road, sidewalk and sky take the prior; ``trainer.ground_weight``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn

from fcndepth.errors import ConfigError
from fcndepth.models.camera import log_depth_score, street_depth, tilted_road_depth
from fcndepth.virtual_city import classes as C

# Classes whose pixels take the prior (the road's depth below the horizon, far above it): every class that is not an
# obstacle (ground, road, sidewalk, sky).
PRIOR_CLASSES = tuple(k for k in range(C.NUM_CLASSES) if k not in C.OBSTACLE_CLASSES)
# Classes of the ground itself (the prior's classes without the sky): the ground logit's target with a sky channel.
GROUND_CLASSES = tuple(k for k in PRIOR_CLASSES if k != C.SKY)
# Where an upright pixel meets the road (VerticalWorld's contact, model.vertical_contact).
CONTACTS = ("centre", "edge")
# The ground logit's initial bias: p = sigmoid(3) = 0.95 everywhere, so the untrained head is near the flat road.
INITIAL_GROUND_LOGIT = 3.0
# A traced graph (ONNX export) unrolls the scan for the example's height; it covers this many rows whatever that
# height, so that an export with dynamic H stays exact on frames up to 4,096 rows high.
TRACED_MAX_ROWS = 4096


def vertical_world_log_depth(p: torch.Tensor, log_road: torch.Tensor,
                             log_contact: torch.Tensor | None = None) -> torch.Tensor:
    """Return the (B, 1, H, W) log depth of the vertical world for prior weights ``p`` and road log depth ``log_road``.

    Solves ``L[H-1] = a[H-1]``, ``L[y] = p[y] a[y] + (1 - p[y]) L[y+1]`` in every column (``a = log_road``) by a
    doubling scan: after the step with shift ``s`` each row holds the composition of the maps of rows
    ``y … y+2s-1``. TorchScript-compatible; the dtype is ``p``'s. Under tracing (ONNX export) the scan covers
    :data:`TRACED_MAX_ROWS` rows, not the example's height, so that the unrolled graph holds for taller frames.

    With ``log_contact`` a ground pixel keeps its own depth ``a`` but hands the upright pixels above it
    ``log_contact`` instead (the road at its top edge, where an upright surface whose lowest pixel is the row above
    meets the road on average): ``U[y] = p[y] c[y] + (1 - p[y]) U[y+1]`` is scanned with ``c = log_contact``, and
    ``L[y] = p[y] a[y] + (1 - p[y]) U[y+1]``.

    Example:
        >>> a = torch.log(torch.tensor([30.0, 20.0, 10.0, 5.0])).view(1, 1, 4, 1)
        >>> p = torch.tensor([0.0, 0.0, 1.0, 1.0]).view(1, 1, 4, 1)  # a wall standing on the road at 10 m
        >>> [round(float(z), 3) for z in vertical_world_log_depth(p, a).exp().flatten()]
        [10.0, 10.0, 10.0, 5.0]
        >>> c = torch.log(torch.tensor([40.0, 25.0, 14.0, 7.0])).view(1, 1, 4, 1)  # the rows' top edges
        >>> [round(float(z), 3) for z in vertical_world_log_depth(p, a, c).exp().flatten()]
        [14.0, 14.0, 10.0, 5.0]
    """
    if log_contact is None:
        return _stand_on_ground(p, log_road)
    handed = _stand_on_ground(p, log_contact)
    below = torch.cat([handed[:, :, 1:], log_road[:, :, -1:]], dim=2)
    depth = p * log_road + (1.0 - p) * below
    return torch.cat([depth[:, :, :-1], log_road[:, :, -1:]], dim=2)


def _stand_on_ground(p: torch.Tensor, log_road: torch.Tensor) -> torch.Tensor:
    """Return the scan of :func:`vertical_world_log_depth` without a contact depth."""
    height = p.shape[2]
    cover = height
    # Nested: TorchScript skips the body of `if not torch.jit.is_scripting()`, not the right side of an `and`.
    if not torch.jit.is_scripting():  # noqa: SIM102
        if torch.jit.is_tracing() or torch.onnx.is_in_onnx_export():
            cover = TRACED_MAX_ROWS
    b = p * log_road
    c = 1.0 - p
    # The bottom row is its own boundary: it takes the road whatever p says there.
    b = torch.cat([b[:, :, :-1], log_road[:, :, -1:]], dim=2)
    c = torch.cat([c[:, :, :-1], torch.zeros_like(c[:, :, -1:])], dim=2)
    shift = 1
    while shift < cover:
        b_next = torch.cat([b[:, :, shift:], torch.zeros_like(b[:, :, :shift])], dim=2)
        c_next = torch.cat([c[:, :, shift:], torch.zeros_like(c[:, :, :shift])], dim=2)
        b = b + c * b_next
        c = c * c_next
        shift *= 2
    return b


def check_contact(contact: str, option: str) -> None:
    """Raise :class:`~fcndepth.errors.ConfigError` naming ``option`` unless ``contact`` is one of :data:`CONTACTS`."""
    if contact not in CONTACTS:
        raise ConfigError(f"{option}: expected one of {', '.join(CONTACTS)}, got {contact!r}")


def road_depths(K: torch.Tensor | None, tilt: torch.Tensor | None, batch: int, height: int, width: int,
                camera_height_m: float, far_m: float, edge: bool,
                device: torch.device) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Return the (B, 1, H, W) float32 depth of the road through each pixel's centre, level or tilted by ``tilt``
    (B, 2), and, with ``edge``, through each pixel's top edge (the contact ``"edge"`` hands up), else None."""
    if tilt is None:
        road = street_depth(K, batch, height, width, camera_height_m, far_m, 0.0, device)
        top = street_depth(K, batch, height, width, camera_height_m, far_m, 0.0, device, -0.5) if edge else None
    else:
        road = tilted_road_depth(K, tilt, height, width, camera_height_m, far_m)
        top = tilted_road_depth(K, tilt, height, width, camera_height_m, far_m, -0.5) if edge else None
    return road, top


def _class_target(class_id: torch.Tensor, classes: tuple[int, ...]) -> torch.Tensor:
    """Return the float target that is 1 where ``class_id`` is one of ``classes``, else 0."""
    return torch.isin(class_id, torch.tensor(classes, device=class_id.device)).float()


def ground_target(class_id: torch.Tensor) -> torch.Tensor:
    """Return the float (B, 1, H, W) target of the ground logit: 1 where ``class_id`` takes the prior, else 0."""
    return _class_target(class_id, PRIOR_CLASSES)


class VerticalWorld(nn.Module):
    """Turn the network's two (or three) last scores into the head's depth score over the vertical world.

    Channel 0 is a residual score, channel 1 the logit of ``p`` (the pixel takes the prior); with ``sky``, channel 2
    the logit of ``s`` (the pixel is sky), and ``p`` means ground only. The depth of
    :func:`vertical_world_log_depth` over the flat road of K and ``camera_height_m`` (``far_m`` at and above the
    horizon) is turned into the score :class:`~fcndepth.models.layers.LogDepthHead` maps to it, and the residual is
    added, as with the flat-road prior. In training mode (eager) the ground logit of the last call is kept in
    ``last_ground_logit`` for :func:`pop_ground_logit`, and in eval mode within :func:`recording_ground`. No
    parameters or buffers; compiles with TorchScript.

    Args:
        min_depth_m, max_depth_m: the head's depth range.
        camera_height_m: the height of the road below the camera.
        far_m: the prior's depth at and above the horizon.
        residual: add channel 0 as a residual score; False ignores it, so that depth is the vertical world's alone.
        contact: where an upright pixel meets the road: ``"centre"``, at the centre of the first ground pixel below
            it (half a row too low on average, so too near); ``"edge"``, at that pixel's top edge (the boundary
            between the two rows: :func:`vertical_world_log_depth`'s ``log_contact``).
        sky: a separate sky score. Without it sky and ground are one class, "takes the prior", whose depth above the
            horizon is ``far_m``; the scan then compounds a small ``p`` row after row, so that an upright surface
            the network is not sure of fades to ``far_m`` with its height (a tall wall called sky with p = 0.05 a
            row keeps a quarter of its contact's weight 27 rows up). With it the scan runs over the ground's
            probability alone, only where the road lies nearer than ``far_m``, and each pixel then takes ``far_m``
            with its own sky probability: ``L = s ln(far_m) + (1 - s) scan(p)``, nothing carried between rows.
    """

    def __init__(self, min_depth_m: float, max_depth_m: float, camera_height_m: float, far_m: float,
                 residual: bool = True, contact: str = "centre", sky: bool = False) -> None:
        super().__init__()
        check_contact(contact, "model.vertical_contact")
        self.min_depth_m, self.max_depth_m = float(min_depth_m), float(max_depth_m)
        self.camera_height_m, self.far_m = float(camera_height_m), float(far_m)
        self.residual = bool(residual)
        self.contact = str(contact)
        self.sky = bool(sky)
        # Keep the ground logit in eval mode too (recording_ground), for outputs that show the mask.
        self.record = False
        self.last_ground_logit: torch.Tensor | None = None

    def log_depth(self, ground_logit: torch.Tensor, K: torch.Tensor | None,
                  tilt: torch.Tensor | None = None, sky_logit: torch.Tensor | None = None) -> torch.Tensor:
        """Return the (B, 1, H, W) float32 log depth of the vertical world for the ground logits, over the level
        road or, with ``tilt`` (B, 2), over the tilted one of :func:`~fcndepth.models.camera.tilted_road_depth`;
        with ``sky_logit`` (B, 1, H, W), the ground's scan where the road lies nearer than ``far_m``, blended
        with ``far_m`` pixel by pixel by the sky's probability."""
        b, _, h, w = ground_logit.shape
        road, edge = road_depths(K, tilt, b, h, w, self.camera_height_m, self.far_m, self.contact == "edge",
                                 ground_logit.device)
        contact = None if edge is None else torch.log(edge)
        p = torch.sigmoid(ground_logit.float())
        if sky_logit is None:
            return vertical_world_log_depth(p, torch.log(road), contact)
        depth = vertical_world_log_depth(p * (road < self.far_m).float(), torch.log(road), contact)
        s = torch.sigmoid(sky_logit.float())
        return s * math.log(self.far_m) + (1.0 - s) * depth

    def forward(self, scores: torch.Tensor, K: torch.Tensor | None, tilt: torch.Tensor | None = None) -> torch.Tensor:
        """Return the (B, 1, H, W) float32 head score for ``scores`` (B, 2, H, W), or (B, 3, H, W) with ``sky``
        (and the road's ``tilt``)."""
        residual, ground_logit = scores[:, :1].float(), scores[:, 1:2].float()
        sky_logit: torch.Tensor | None = None
        if self.sky:
            sky_logit = scores[:, 2:3].float()
        if (self.training or self.record) and not torch.jit.is_scripting():
            self.last_ground_logit = scores[:, 1:].float()
        score = log_depth_score(self.log_depth(ground_logit, K, tilt, sky_logit), self.min_depth_m,
                                self.max_depth_m)
        return score + residual if self.residual else score

    def extra_repr(self) -> str:
        """Return the settings shown by ``print(model)``."""
        return (f"camera_height_m={self.camera_height_m}, far_m={self.far_m}, residual={self.residual}, "
                f"contact={self.contact!r}, sky={self.sky}")


def pop_ground_logit(model: nn.Module) -> torch.Tensor | None:
    """Return (and forget) the ground logit (B, 1, H, W) of ``model``'s last training call, with the sky logit as a
    second channel where the vertical world has a sky channel, or None if it has no vertical world."""
    for module in model.modules():
        if isinstance(module, VerticalWorld) and module.last_ground_logit is not None:
            logit, module.last_ground_logit = module.last_ground_logit, None
            return logit
    return None


@contextmanager
def recording_ground(model: nn.Module) -> Iterator[None]:
    """Within the block, ``model``'s vertical world keeps its ground logit in eval mode too (:func:`pop_ground_logit`
    returns it after each call); a model without one is left as it is."""
    heads = [m for m in model.modules() if isinstance(m, VerticalWorld)]
    for head in heads:
        head.record = True
    try:
        yield
    finally:
        for head in heads:
            head.record, head.last_ground_logit = False, None


def ground_probability(model: nn.Module) -> torch.Tensor | None:
    """Return (and forget) the (B, 1, H, W) float32 probability that each pixel takes the prior (ground or sky) of
    ``model``'s last recorded call, or None if it has no vertical world (:func:`recording_ground`); with a sky
    channel, ``s + (1 - s) p``."""
    logit = pop_ground_logit(model)
    if logit is None:
        return None
    prob = torch.sigmoid(logit.detach().float())
    if prob.shape[1] == 1:
        return prob
    ground, sky = prob[:, :1], prob[:, 1:2]
    return sky + (1.0 - sky) * ground


# The tilt error (radians) at which tilt_loss turns from quadratic to linear: 0.01 is 0.57 degrees, about 2.5 rows
# of horizon at the main job's 128 x 416.
TILT_SCALE = 0.01


def road_tilt_from_pose(T_world_cam: torch.Tensor) -> torch.Tensor:
    """Return the (..., 2) tilt ``(a, b)`` of :func:`~fcndepth.models.camera.tilted_road_depth` of a camera with pose
    ``T_world_cam`` (..., 4, 4) (world z up, camera x right, y down, z forward) over the plane z = 0: the world's
    down direction in camera coordinates, ``n = Rᵀ (0, 0, -1)``, divided by its y component."""
    n = -T_world_cam[..., 2, :3]  # R's third row: the world's z axis in camera coordinates
    return torch.stack([n[..., 0] / n[..., 1], n[..., 2] / n[..., 1]], dim=-1)


def pop_tilt(model: nn.Module) -> torch.Tensor | None:
    """Return (and forget) the (B, 2) road tilt of ``model``'s last training call, or None if it has no tilt head."""
    for module in model.modules():
        tilt = getattr(module, "last_tilt", None)
        if isinstance(tilt, torch.Tensor):
            module.last_tilt = None
            return tilt
    return None


def tilt_loss(tilt: torch.Tensor, target: torch.Tensor, max_tilt: float) -> torch.Tensor:
    """Return the mean Huber loss of the predicted road ``tilt`` (B, 2) against ``target`` (B, 2), in units of
    :data:`TILT_SCALE`, over the samples whose target the head can reach (both components within ``max_tilt``:
    a drone's steep views are left out); 0 where there are none."""
    reachable = (target.abs() <= max_tilt).all(dim=1) & torch.isfinite(target).all(dim=1)
    if not bool(reachable.any()):
        return tilt.sum() * 0.0
    err = (tilt[reachable].float() - target[reachable].float()) / TILT_SCALE
    return nn.functional.huber_loss(err, torch.zeros_like(err), delta=1.0)


def ground_loss(logit: torch.Tensor, class_id: torch.Tensor) -> torch.Tensor:
    """Return the mean binary cross-entropy of the ground ``logit`` (B, 1, H, W) against ``class_id``'s target
    (:func:`ground_target`); for (B, 2, H, W), ground and sky logits (:func:`pop_ground_logit`), the sum of the
    ground's against :data:`GROUND_CLASSES` and the sky's against the sky class."""
    bce = nn.functional.binary_cross_entropy_with_logits
    if logit.shape[1] == 1:
        return bce(logit.float(), ground_target(class_id))
    return bce(logit[:, :1].float(), _class_target(class_id, GROUND_CLASSES)) + \
        bce(logit[:, 1:2].float(), _class_target(class_id, (C.SKY,)))


__all__ = ["CONTACTS", "GROUND_CLASSES", "PRIOR_CLASSES", "TILT_SCALE", "VerticalWorld", "check_contact", "ground_loss",
           "ground_probability", "ground_target", "pop_ground_logit", "pop_tilt", "recording_ground", "road_depths",
           "road_tilt_from_pose", "tilt_loss", "vertical_world_log_depth"]
