"""The frame renderer: ray casting, materials, sun light with shadow-mapped cast shadows, sky.

One call of :meth:`Renderer.render` returns the colour image and the exact geometry of a pinhole view:
camera-z depth (inf on sky), spherical range, per-pixel class id and object instance id. Cast shadows come
from a shadow map: for each texel of a grid on the ground plane, a ray towards the sun records the height of
the highest occluder; a point is shadowed where its texel's occluder lies above it. The ambient (sky) light of
the ground can be occluded as well (:class:`AmbientOcclusionMap`, ``data.ambient_occlusion``): dark under a
parked car and along the foot of a wall, as a real road is. Foliage out of view can dapple the ground with
shadows as well (:class:`CanopyShadows`, ``data.canopy_shadow_fraction``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.noise import fade, noise2_octaves
from fcndepth.virtual_city.raycast import (
    box_corners,
    cast_rects,
    ground_t,
    pixel_dirs,
    screen_rects,
    surface_normals,
)
from fcndepth.virtual_city.shading import Lighting, ground_albedo, object_albedo, shade, sky_color
from fcndepth.virtual_city.world import BOX, World

MAX_PIXELS = 2048 * 4096
# Primitives whose bottom is at most this high occlude the ground's ambient light (car bodies, walls, trunks);
# higher ones (tree crowns, overpasses, signs) are left to the sun's shadow map.
AO_MAX_BOTTOM_M = 0.6
# A primitive's occlusion reaches this many times its height from its footprint, at most AO_MAX_REACH_M, and
# fades to zero there.
AO_REACH = 3.0
AO_MAX_REACH_M = 15.0


@dataclass
class Frame:
    """A rendered view. ``depth`` is camera z (inf where sky), ``range_m`` the distance along the ray.

    ``instance_id`` is the :attr:`~fcndepth.virtual_city.world.Primitives.instance` of the object each pixel
    sees, 0 on the ground and the sky.

    Shape:
        rgb: (H, W, 3) float32 in [0, 1]; depth, range_m: (H, W) float32; class_id, instance_id: (H, W) int64.
    """

    rgb: torch.Tensor | None
    depth: torch.Tensor
    range_m: torch.Tensor
    class_id: torch.Tensor
    instance_id: torch.Tensor


def check_resolution(height: int, width: int) -> None:
    """Raise ConfigError unless ``height`` × ``width`` is a resolution the renderer can do."""
    if not (isinstance(height, int) and isinstance(width, int)) or height < 8 or width < 8:
        raise ConfigError(f"resolution: height and width must be integers >= 8, got {height!r} x {width!r}")
    if height * width > MAX_PIXELS:
        raise ConfigError(f"resolution: {height} x {width} exceeds the renderer's limit of {MAX_PIXELS} pixels")


class ShadowMap:
    """Occluder heights on a ground grid, looked up along the sun direction (see the module docstring)."""

    def __init__(self, world: World, sun_dir: torch.Tensor, region: tuple[float, float, float, float],
                 texel_m: float, device: torch.device) -> None:
        self.sun = sun_dir
        self.texel_m = texel_m
        self.x0, self.y0 = region[0], region[2]
        self.nx = max(2, int((region[1] - region[0]) / texel_m) + 1)
        self.ny = max(2, int((region[3] - region[2]) / texel_m) + 1)
        prims = world.prims.to(device)
        top = float((prims.center[:, 2] + prims.half[:, 2]).max()) + 1.0 if len(prims) else 1.0
        qy, qx = torch.meshgrid(torch.arange(self.ny, device=device, dtype=torch.float32),
                                torch.arange(self.nx, device=device, dtype=torch.float32), indexing="ij")
        ground = torch.stack((self.x0 + qx * texel_m, self.y0 + qy * texel_m, torch.zeros_like(qx)), -1).reshape(-1, 3)
        lift = top / float(sun_dir[2])
        origins = ground + lift * sun_dir
        dirs = (-sun_dir).expand_as(origins).contiguous()
        corners = box_corners(prims)
        q = self._ground_proj(corners.reshape(-1, 3)).reshape(-1, 8, 2)
        u0 = ((q[..., 0].amin(1) - self.x0) / texel_m).floor().clamp(0, self.nx - 1)
        u1 = ((q[..., 0].amax(1) - self.x0) / texel_m).ceil().clamp(0, self.nx - 1)
        v0 = ((q[..., 1].amin(1) - self.y0) / texel_m).floor().clamp(0, self.ny - 1)
        v1 = ((q[..., 1].amax(1) - self.y0) / texel_m).ceil().clamp(0, self.ny - 1)
        inside = (q[..., 0].amax(1) >= self.x0) & (q[..., 1].amax(1) >= self.y0) & \
                 (q[..., 0].amin(1) <= self.x0 + self.nx * texel_m) & (q[..., 1].amin(1) <= self.y0 + self.ny * texel_m)
        ids = inside.nonzero().squeeze(1)
        rects = torch.stack((u0, u1, v0, v1), 1).long()[ids]
        hits = cast_rects(prims, ids, rects, origins, dirs, self.nx)
        height = top - hits.t * float(sun_dir[2])
        self.height = torch.where(torch.isfinite(hits.t), height, torch.zeros_like(height)).reshape(self.ny, self.nx)

    def _ground_proj(self, p: torch.Tensor) -> torch.Tensor:
        s = self.sun
        return p[:, :2] - (p[:, 2:3] / s[2]) * s[:2]

    def shadow(self, p: torch.Tensor, bias_m: float = 0.25, soft_m: float = 0.5) -> torch.Tensor:
        """Return the (N,) shadow fraction (0 lit .. 1 dark) of world points ``p`` (N, 3).

        The occluder height is interpolated bilinearly and compared softly (over ``soft_m`` metres), which
        gives shadow edges about a texel wide instead of stair steps.
        """
        q = self._ground_proj(p)
        gx = (q[:, 0] - self.x0) / (self.texel_m * (self.nx - 1)) * 2 - 1
        gy = (q[:, 1] - self.y0) / (self.texel_m * (self.ny - 1)) * 2 - 1
        grid = torch.stack((gx, gy), -1)[None, None]
        h = F.grid_sample(self.height[None, None], grid, mode="bilinear", padding_mode="zeros", align_corners=True)
        return ((h[0, 0, 0] - p[:, 2] - bias_m) / soft_m).clamp(0, 1)


class AmbientOcclusionMap:
    """The share of the sky's ambient light that the objects standing on the ground hide from it, on a grid.

    For a ground point at distance ``d`` from the footprint of a box standing on the ground with top ``h``, the
    hidden share of the cosine-weighted sky is that of an infinite wall, ``(1 - d / sqrt(d² + h²)) / 2`` (the view
    factor of a strip), less the gap below a raised box (a car body ``c`` above the road: seen from the point
    through its whole depth ``W``, ``(1 - (d + W) / sqrt((d + W)² + c²)) / 2``), times the share of the half
    sky that the footprint spans in azimuth from the point (``(2/π) atan(L / 2d)`` facing the middle of an edge
    of length ``L``). Under a raised box, at ``e`` inside its nearest edge, the sky shows only through the gap:
    ``1 - c² / (c² + e²) / 2`` is hidden (0.5 at the edge, nearly all under a car's middle). Overlapping objects
    take the larger share, and each one's reaches :data:`AO_REACH` times its height (at most
    :data:`AO_MAX_REACH_M`), fading to zero there. Ellipsoids and primitives higher than :data:`AO_MAX_BOTTOM_M`
    above the ground are left out. Computed once per sequence over ``region`` = (x0, x1, y0, y1) and read
    bilinearly, like :class:`ShadowMap`.
    """

    def __init__(self, world: World, region: tuple[float, float, float, float], texel_m: float,
                 device: torch.device) -> None:
        self.texel_m = float(texel_m)
        self.x0, self.y0 = float(region[0]), float(region[2])
        self.nx = max(2, int((region[1] - region[0]) / texel_m) + 1)
        self.ny = max(2, int((region[3] - region[2]) / texel_m) + 1)
        self.hidden = torch.zeros(self.ny, self.nx, dtype=torch.float32, device=device)
        prims = world.prims
        bottom = prims.center[:, 2] - prims.half[:, 2]
        top = prims.center[:, 2] + prims.half[:, 2]
        keep = (prims.kind == BOX) & (bottom <= AO_MAX_BOTTOM_M) & (top > 0)
        for center, half, yaw, low, high in zip(prims.center[keep].tolist(), prims.half[keep].tolist(),
                                                prims.yaw[keep].tolist(), bottom[keep].tolist(), top[keep].tolist()):
            self._add(center, half, yaw, max(low, 0.0), high)

    def _add(self, center: list[float], half: list[float], yaw: float, clearance: float, top: float) -> None:
        """Take the larger of the grid's hidden share and one box's over the texels it reaches."""
        reach = min(AO_REACH * top, AO_MAX_REACH_M)
        radius = math.hypot(half[0], half[1]) + reach
        u0 = max(0, math.floor((center[0] - radius - self.x0) / self.texel_m))
        u1 = min(self.nx - 1, math.ceil((center[0] + radius - self.x0) / self.texel_m))
        v0 = max(0, math.floor((center[1] - radius - self.y0) / self.texel_m))
        v1 = min(self.ny - 1, math.ceil((center[1] + radius - self.y0) / self.texel_m))
        if u0 > u1 or v0 > v1:
            return
        dev = self.hidden.device
        x = self.x0 + torch.arange(u0, u1 + 1, device=dev, dtype=torch.float32) * self.texel_m - center[0]
        y = self.y0 + torch.arange(v0, v1 + 1, device=dev, dtype=torch.float32) * self.texel_m - center[1]
        y, x = torch.meshgrid(y, x, indexing="ij")
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * x + s * y, -s * x + c * y  # the texels in the box's own axes
        ex, ey = lx.abs() - half[0], ly.abs() - half[1]  # beyond the footprint's faces
        d = torch.hypot(ex.clamp_min(0), ey.clamp_min(0))
        depth = torch.where(ey > ex, torch.full_like(d, 2 * half[1]), torch.full_like(d, 2 * half[0]))
        wall = 0.5 * ((d + depth) / torch.sqrt((d + depth) ** 2 + clearance ** 2) - d / torch.sqrt(d ** 2 + top ** 2))
        # The azimuth the footprint spans from the texel: the widest angle between the directions to its corners,
        # measured from the direction to its centre.
        angles = []
        for a in (-1.0, 1.0):
            for b in (-1.0, 1.0):
                vx, vy = a * half[0] - lx, b * half[1] - ly  # to the corner; (-lx, -ly) is to the centre
                angles.append(torch.atan2(-lx * vy + ly * vx, -lx * vx - ly * vy))
        angles = torch.stack(angles)
        span = (angles.amax(0) - angles.amin(0)) / math.pi
        fade_out = (1 - (d / reach) ** 2).clamp_min(0) ** 2
        outside = wall * span * fade_out
        e = (-torch.maximum(ex, ey)).clamp_min(0)
        inside = 1 - 0.5 * clearance ** 2 / (clearance ** 2 + e ** 2 + 1e-12)
        hidden = torch.where(torch.maximum(ex, ey) > 0, outside, inside).clamp(0, 1)
        view = self.hidden[v0:v1 + 1, u0:u1 + 1]
        torch.maximum(view, hidden, out=view)

    def ambient(self, p: torch.Tensor) -> torch.Tensor:
        """Return the (N,) share of the ambient light that reaches ground points ``p`` (N, 3) (1 outside the grid)."""
        p = p.to(self.hidden)
        gx = (p[:, 0] - self.x0) / (self.texel_m * (self.nx - 1)) * 2 - 1
        gy = (p[:, 1] - self.y0) / (self.texel_m * (self.ny - 1)) * 2 - 1
        grid = torch.stack((gx, gy), -1)[None, None]
        h = F.grid_sample(self.hidden[None, None], grid, mode="bilinear", padding_mode="zeros", align_corners=True)
        return 1 - h[0, 0, 0]


# Points of the noise lattice (drawn once per canopy from its seed) whose density sets the shadow threshold.
CANOPY_THRESHOLD_SAMPLES = 16384


@dataclass
class CanopyShadows:
    """Dappled shadows on the ground of foliage that stands out of view (KITTI's residential streets lie under
    trees whose crowns the camera does not see): a pure function of the ground point, so a static shadow stays
    put from frame to frame and the flow stays exact.

    Crown-sized patches (``patch_m``) mixed with leaf-sized gaps (``leaf_m``) give a density; the ground is in
    shadow where the density exceeds the threshold that leaves ``coverage`` of the ground in shadow (a quantile
    over :data:`CANOPY_THRESHOLD_SAMPLES` points). The leaves fade to their mean where a pixel's footprint
    outgrows them, and the shadow's edge softens with them, so distant dapples do not shimmer. Only the sun's
    light is taken (as by the shadow map): an overcast sky shows them faintly.
    """

    coverage: float
    leaf_m: float
    patch_m: float
    seed: int

    def __post_init__(self) -> None:
        if not 0.0 < self.coverage < 1.0:
            raise ConfigError(f"canopy coverage: expected a share in (0, 1), got {self.coverage!r}")
        if not (self.leaf_m > 0 and self.patch_m > 0):
            raise ConfigError(f"canopy leaf_m, patch_m: expected sizes > 0 m, got {self.leaf_m!r}, {self.patch_m!r}")
        gen = torch.Generator().manual_seed(int(self.seed))
        span = 256.0 * max(self.leaf_m, self.patch_m)  # the lattice's period at the coarser scale
        xy = torch.rand(2, CANOPY_THRESHOLD_SAMPLES, generator=gen) * span
        self.threshold = float(torch.quantile(self._density(xy[0], xy[1], None), 1.0 - self.coverage))

    def _density(self, x: torch.Tensor, y: torch.Tensor, footprint_m: torch.Tensor | None) -> torch.Tensor:
        patch, leaf = noise2_octaves(x, y, (self.patch_m, self.leaf_m), (self.seed, self.seed + 1))
        if footprint_m is not None:
            leaf = 0.5 + fade(self.leaf_m, footprint_m) * (leaf - 0.5)
        return 0.6 * patch + 0.4 * leaf

    def shadow(self, x: torch.Tensor, y: torch.Tensor, footprint_m: torch.Tensor) -> torch.Tensor:
        """Return the (N,) shadow fraction (0 lit .. 1 dark) at ground points (x, y) seen with pixel footprint
        ``footprint_m`` (m)."""
        density = self._density(x, y, footprint_m)
        soft = 0.03 + 0.12 * (1.0 - fade(self.leaf_m, footprint_m))
        return ((density - self.threshold) / soft + 0.5).clamp(0, 1)

    def to_dict(self) -> dict:
        """Return the canopy as plain JSON-ready values (for a sequence's metadata)."""
        return {"coverage": self.coverage, "leaf_m": self.leaf_m, "patch_m": self.patch_m, "seed": self.seed}


class Renderer:
    """Renders views of one world under one lighting.

    Args:
        world: the city.
        lighting: sun and sky.
        height, width: image size in pixels.
        render_distance_m: objects farther than this are not drawn (the ground is drawn to the horizon).
        device: torch device for the work.
    """

    def __init__(self, world: World, lighting: Lighting, height: int, width: int,
                 render_distance_m: float = 300.0, device: str | torch.device = "cpu") -> None:
        check_resolution(height, width)
        if render_distance_m <= 0:
            raise ConfigError(f"render_distance_m: expected a positive distance, got {render_distance_m!r}")
        self.device = torch.device(device)
        self.world = world
        self.prims = world.prims.to(self.device)
        self.light = lighting
        self.height, self.width = height, width
        self.render_distance_m = float(render_distance_m)
        self.shadow_map: ShadowMap | None = None
        self.ambient_map: AmbientOcclusionMap | None = None
        self.canopy: CanopyShadows | None = None

    def build_ambient_occlusion(self, region: tuple[float, float, float, float], texel_m: float = 0.2) -> None:
        """Compute the ambient occlusion of the ground over ``region`` = (x0, x1, y0, y1) metres (once per
        sequence; :class:`AmbientOcclusionMap`)."""
        self.ambient_map = AmbientOcclusionMap(self.world, region, texel_m, self.device)

    def build_shadows(self, region: tuple[float, float, float, float], texel_m: float = 0.4) -> None:
        """Compute the shadow map over ``region`` = (x0, x1, y0, y1) metres of the ground (once per sequence)."""
        sun = torch.tensor(self.light.sun_dir, dtype=torch.float32, device=self.device)
        self.shadow_map = ShadowMap(self.world, sun, region, texel_m, self.device)

    def render(self, K: torch.Tensor, T_world_cam: torch.Tensor, color: bool = True) -> Frame:
        """Return the :class:`Frame` seen by a pinhole camera with intrinsics K (3, 3) at pose T_world_cam (4, 4)."""
        h, w = self.height, self.width
        K = K.to(self.device, torch.float32)
        T = T_world_cam.to(self.device, torch.float32)
        R, o = T[:3, :3], T[:3, 3]
        T_cam_world = torch.linalg.inv(T_world_cam.to(self.device, torch.float64)).to(torch.float32)
        dirs = pixel_dirs(K, R, h, w)
        ids, rects = screen_rects(self.prims, K, T_cam_world, h, w, self.render_distance_m)
        hits = cast_rects(self.prims, ids, rects, o[None], dirs, w)
        t_ground = ground_t(o[None], dirs)
        on_ground = t_ground < hits.t
        t = torch.where(on_ground, t_ground, hits.t)
        prim = torch.where(on_ground, torch.full_like(hits.prim, -1), hits.prim)
        sky = ~torch.isfinite(t)
        norm = dirs.norm(dim=1)
        cls = torch.full((h * w,), C.SKY, dtype=torch.long, device=self.device)
        on_obj = prim >= 0
        cls[on_obj] = self.prims.class_id[prim[on_obj]]
        instance = torch.zeros((h * w,), dtype=torch.long, device=self.device)
        instance[on_obj] = self.prims.instance[prim[on_obj]]
        rgb = None
        if color:
            rgb, ground_cls = self._colour(K, o, dirs, norm, t, prim, on_ground, sky)
            cls[on_ground] = ground_cls
        else:
            cls[on_ground] = C.GROUND
        return Frame(rgb=rgb, depth=t.reshape(h, w), range_m=(t * norm).reshape(h, w), class_id=cls.reshape(h, w),
                     instance_id=instance.reshape(h, w))

    def _colour(self, K, o, dirs, norm, t, prim, on_ground, sky):
        n = dirs.shape[0]
        rgb = torch.empty(n, 3, device=self.device)
        si = sky.nonzero().squeeze(1)
        gi = on_ground.nonzero().squeeze(1)
        oi = (prim >= 0).nonzero().squeeze(1)
        unit = dirs / norm[:, None]
        rgb[si] = sky_color(unit[si], self.light)
        f = float(K[0, 0])
        hi = torch.cat((gi, oi))
        p = o[None] + t[hi, None] * dirs[hi]
        pg, po = p[: len(gi)], p[len(gi):]
        # Pixel footprint on the surface (m): grows with distance and with grazing incidence.
        cos_g = unit[gi, 2].abs().clamp_min(0.02)
        footprint_g = (t[gi] * norm[gi] / f) / cos_g.sqrt()
        albedo_g, ground_cls = ground_albedo(pg[:, 0], pg[:, 1], footprint_g, self.world.roads, self.world.seed)
        normal_g = torch.zeros(len(gi), 3, device=self.device)
        normal_g[:, 2] = 1.0
        ids = prim[oi]
        nrm, p_local, face = surface_normals(self.prims, ids, o[None].expand(len(oi), 3), dirs[oi], t[oi])
        cos_o = (nrm * unit[oi]).sum(1).abs().clamp_min(0.05)
        albedo_o = object_albedo(self.prims, ids, po, nrm, p_local, face, (t[oi] * norm[oi] / f) / cos_o.sqrt())
        albedo, normal = torch.cat((albedo_g, albedo_o)), torch.cat((normal_g, nrm))
        shadow = None
        if self.shadow_map is not None:
            # Neighbouring texels' rays meet a sunlit wall texel·tan(elevation) apart: bias by that.
            sd = self.light.sun_dir
            slope = sd[2] / max(1e-3, (sd[0] ** 2 + sd[1] ** 2) ** 0.5)
            shadow = self.shadow_map.shadow(p, 0.15 + 1.5 * self.shadow_map.texel_m * min(slope, 4.0))
        if self.canopy is not None:
            dapple = self.canopy.shadow(pg[:, 0], pg[:, 1], footprint_g)
            dapple = torch.cat((dapple, torch.zeros(len(oi), device=p.device)))  # the ground's only
            shadow = dapple if shadow is None else 1 - (1 - shadow) * (1 - dapple)
        ambient = None
        if self.ambient_map is not None:
            ambient = torch.cat((self.ambient_map.ambient(pg), torch.ones(len(oi), device=self.device)))
        rgb[hi] = shade(albedo, normal, self.light, shadow, ambient)
        return rgb.clamp(0, 1).reshape(self.height, self.width, 3), ground_cls
