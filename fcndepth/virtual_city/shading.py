"""Procedural materials, ground textures, sky and sun light.

Every texture is a function of the hit point's world (or object) coordinates and every light term is
view-independent (Lambertian + ambient), so a static surface has the same colour in every frame: warping
a frame by the exact flow reproduces the next one. Details smaller than a pixel fade to their mean
(:func:`fcndepth.virtual_city.noise.fade`) so that distant façades and lane markings do not shimmer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city import world as W
from fcndepth.virtual_city.noise import fade, hash01, noise2, noise2_octaves


@dataclass
class Lighting:
    """Sun and sky of one sequence (time of day, weather), drawn by :func:`sample_lighting`.

    ``sun_dir`` points from the scene towards the sun (unit, world frame).
    """

    sun_dir: tuple[float, float, float]
    sun_rgb: tuple[float, float, float]
    ambient_rgb: tuple[float, float, float]
    sky_zenith: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    cloud_cover: float
    seed: int

    def to_dict(self) -> dict:
        """Return the lighting as plain JSON-ready values."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def sample_lighting(rng: np.random.Generator, seed: int) -> Lighting:
    """Return a random daytime lighting: sun elevation 12-65°, overcast to clear."""
    elev = np.deg2rad(rng.uniform(12.0, 65.0))
    azim = rng.uniform(0, 2 * np.pi)
    sun_dir = (np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev))
    warm = 1.0 - np.sin(elev)  # low sun is warmer and weaker
    cloud = float(rng.uniform(0.0, 0.8))
    sun_strength = rng.uniform(0.9, 1.25) * (1.0 - 0.5 * cloud)
    sun = np.array((1.0, 0.95 - 0.12 * warm, 0.88 - 0.25 * warm)) * sun_strength
    ambient = np.array((0.34, 0.37, 0.42)) * rng.uniform(0.85, 1.1) * (1.0 + 0.5 * cloud)
    # KITTI's auto-exposure leaves most skies nearly white: a pale zenith and a bright horizon.
    zenith = np.array((0.45, 0.62, 0.88)) * (1 - cloud) + np.array((0.80, 0.82, 0.84)) * cloud
    horizon = np.array((0.90, 0.93, 0.97)) * (1 - cloud * 0.5) + np.array((0.93, 0.93, 0.93)) * cloud * 0.5
    r = lambda a: tuple(float(v) for v in a)  # noqa: E731
    return Lighting(r(sun_dir), r(sun), r(ambient), r(zenith), r(horizon), cloud, int(seed))


def sky_color(dirs: torch.Tensor, light: Lighting) -> torch.Tensor:
    """Return the (N, 3) sky colour seen along unit directions ``dirs`` (N, 3): gradient, sun glow, clouds."""
    dev, dt = dirs.device, dirs.dtype
    zen = torch.tensor(light.sky_zenith, device=dev, dtype=dt)
    hor = torch.tensor(light.sky_horizon, device=dev, dtype=dt)
    elev = dirs[:, 2].clamp(-1, 1)
    w = (elev.clamp_min(0) / 0.5).clamp(0, 1).sqrt()[:, None]
    col = hor + (zen - hor) * w
    sun = torch.tensor(light.sun_dir, device=dev, dtype=dt)
    glow = (dirs @ sun).clamp_min(0).pow(48)[:, None] * torch.tensor(light.sun_rgb, device=dev, dtype=dt) * 0.6
    # Clouds: noise on the plane z = 1 the direction points to (a pure function of the direction).
    up = elev.clamp_min(0.02)
    px, py = dirs[:, 0] / up * 2.0, dirs[:, 1] / up * 2.0
    n_big, n_small = noise2_octaves(px, py, (1.3, 0.45), (light.seed, light.seed + 1))
    dens = 0.6 * n_big + 0.4 * n_small
    cover = ((dens - (1.0 - light.cloud_cover)) * 3.0).clamp(0, 1) * (elev > 0).to(dt) * (elev / 0.05).clamp(0, 1)
    cloud = torch.tensor((0.88, 0.88, 0.90), device=dev, dtype=dt) * (0.8 + 0.2 * dens[:, None])
    return (col + glow) * (1 - cover[:, None]) + cloud * cover[:, None]


def _line(dist: torch.Tensor, half_width: float, fp: torch.Tensor) -> torch.Tensor:
    """Return the coverage (0..1) of a stripe of ``half_width`` at signed distance ``dist``, box-filtered."""
    return ((half_width - dist.abs()) / fp + 0.5).clamp(0, 1)


def _nearest_road(coord: torch.Tensor, centres: np.ndarray, halves: np.ndarray, walks: np.ndarray, lanes: np.ndarray):
    c = torch.as_tensor(centres, dtype=coord.dtype, device=coord.device)
    rel = coord[:, None] - c[None]
    idx = rel.abs().argmin(1)
    across = rel.gather(1, idx[:, None])[:, 0]
    pick = lambda a: torch.as_tensor(a, dtype=coord.dtype, device=coord.device)[idx]  # noqa: E731
    return across, pick(halves), pick(walks), pick(lanes)


def ground_albedo(x: torch.Tensor, y: torch.Tensor, fp: torch.Tensor, roads: W.RoadGrid, seed: int):
    """Return the ground's (N, 3) albedo and (N,) class id at world (x, y) with pixel footprint ``fp`` (m)."""
    ax, hx, sx, lx = _nearest_road(x, roads.x_m, roads.x_half_m, roads.x_sidewalk_m, roads.x_lanes)
    ay, hy, sy, ly = _nearest_road(y, roads.y_m, roads.y_half_m, roads.y_sidewalk_m, roads.y_lanes)
    on_x, on_y = ax.abs() < hx, ay.abs() < hy
    road = on_x | on_y
    walk = ~road & ((ax.abs() < hx + sx) | (ay.abs() < hy + sy))
    n_fine, n_mid, n_big = noise2_octaves(x, y, (0.35, 2.5, 15.0), (seed, seed + 1, seed + 2))
    f_fine = fade(0.35, fp)
    # Asphalt: dark, mottled, with patches.
    asphalt = 0.30 + 0.12 * (n_mid - 0.5) + 0.08 * (n_big - 0.5) + 0.18 * f_fine * (n_fine - 0.5)
    lw = roads.lane_width_m
    marks = torch.zeros_like(x)
    for across, half, lanes, along, other in ((ax, hx, lx, y, on_y), (ay, hy, ly, x, on_x)):
        edge = lanes * lw
        sep = torch.zeros_like(x)
        dashed = (torch.remainder(along, 9.0) < 3.0).to(x.dtype)
        centre = torch.maximum(_line(across - 0.12, 0.06, fp), _line(across + 0.12, 0.06, fp))
        for k in (1, 2, 3):
            lane_k = (lanes > k).to(x.dtype)
            sep = torch.maximum(sep, lane_k * dashed * _line(across.abs() - k * lw, 0.07, fp))
        border = _line(across.abs() - edge, 0.08, fp)
        m = torch.maximum(torch.maximum(centre, sep), border) * (across.abs() < half).to(x.dtype) * (~other).to(x.dtype)
        marks = torch.maximum(marks, m)
    # Zebra crossings just before each intersection.
    for across_a, half_a, walk_a, across_b, half_b in ((ax, hx, sx, ay, hy), (ay, hy, sy, ax, hx)):
        dist = across_a.abs() - half_a - walk_a
        in_band = (dist > 0) & (dist < 3.0) & (across_b.abs() < half_b)
        stripes = (torch.remainder(across_b, 1.2) < 0.6).to(x.dtype)
        f = fade(0.6, fp)
        marks = torch.maximum(marks, in_band.to(x.dtype) * (f * stripes + (1 - f) * 0.5))
    road_rgb = asphalt[:, None].expand(-1, 3) * torch.tensor((1.0, 1.0, 1.04), device=x.device)
    road_rgb = road_rgb + marks[:, None] * (0.85 - road_rgb)
    # Sidewalk: slabs with joints, a kerb stone at the road edge.
    rx, ry = torch.remainder(x, 1.2), torch.remainder(y, 1.2)
    to_joint = torch.minimum(torch.minimum(rx, 1.2 - rx), torch.minimum(ry, 1.2 - ry))
    joint = _line(to_joint, 0.03, fp) * fade(1.2, fp)
    pave = 0.55 + 0.10 * (n_mid - 0.5) + 0.14 * f_fine * (n_fine - 0.5) - 0.15 * joint
    dist_kerb = torch.minimum((ax.abs() - hx).abs(), (ay.abs() - hy).abs())
    kerb = (dist_kerb < 0.3).to(x.dtype)
    pave = pave * (1 - kerb) + 0.68 * kerb
    walk_rgb = pave[:, None] * torch.tensor((1.0, 0.98, 0.95), device=x.device)
    # Grass with dirt patches.
    green = torch.tensor((0.26, 0.36, 0.14), device=x.device)
    dirt = torch.tensor((0.40, 0.34, 0.26), device=x.device)
    patch = ((n_big - 0.6) * 4).clamp(0, 1)[:, None]
    grass_rgb = (green * (0.75 + 0.5 * n_mid[:, None] + 0.6 * f_fine[:, None] * (n_fine[:, None] - 0.5))) * (1 - patch)
    grass_rgb = grass_rgb + dirt * patch
    rgb = torch.where(road[:, None], road_rgb, torch.where(walk[:, None], walk_rgb, grass_rgb))
    cls = torch.where(road, C.ROAD, torch.where(walk, C.SIDEWALK, C.GROUND))
    return rgb, cls


def plane_coords(p: torch.Tensor, normal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Return 2-D texture coordinates of points ``p`` (N, 3): the two world axes most parallel to the surface."""
    n = normal.abs()
    top = n[:, 2] >= torch.maximum(n[:, 0], n[:, 1])
    side_x = n[:, 0] >= n[:, 1]
    u = torch.where(top | ~side_x, p[:, 0], p[:, 1])
    v = torch.where(top, p[:, 1], p[:, 2])
    return u, v


def _facade(base, half, param, p_local, face, fp):
    """Return façade colours: a grid of windows (shop fronts on the ground floor), a roof on top."""
    along = torch.where(face == 0, p_local[:, 1] + half[:, 1], p_local[:, 0] + half[:, 0])
    height = p_local[:, 2] + half[:, 2]
    floor_h = 3.0 + torch.remainder(param, 7.0) * 0.15
    col_w = 2.2 + torch.remainder(torch.floor(param / 7.0), 9.0) * 0.25
    cu, cv = along / col_w, height / floor_h
    fu, fv = cu - torch.floor(cu), cv - torch.floor(cv)
    ground_floor = height < floor_h
    win = torch.where(ground_floor, (fu > 0.1) & (fu < 0.9) & (fv > 0.05) & (fv < 0.8),
                      (fu > 0.22) & (fu < 0.78) & (fv > 0.3) & (fv < 0.82)).to(base.dtype)
    cover = torch.where(ground_floor, 0.6, 0.29)
    f_win = fade(torch.minimum(col_w, floor_h) * 0.5, fp)
    win = (f_win * win + (1 - f_win) * cover)[:, None]
    pane = hash01(torch.floor(cu).long(), torch.floor(cv).long(), seed=param.long())[:, None]
    glass = torch.tensor((0.12, 0.15, 0.20), device=base.device) + 0.25 * pane
    facade = base * (1 - win) + glass * win
    roof = torch.tensor((0.35, 0.34, 0.33), device=base.device) * (base.mean(1, keepdim=True) / 0.65)
    return torch.where((face == 2)[:, None], roof, facade)


def _sign(base, half, param, p_local, fp):
    su, sv = (p_local[:, 1] + half[:, 1]) / 0.35, (p_local[:, 2] + half[:, 2]) / 0.3
    text = (hash01(torch.floor(su).long(), torch.floor(sv).long(), seed=param.long()) > 0.55) & \
        (torch.remainder(sv, 1.0) > 0.3)
    border = (p_local[:, 1].abs() > half[:, 1] - 0.08) | (p_local[:, 2].abs() > half[:, 2] - 0.08)
    white = ((text | border).to(base.dtype) * fade(0.3, fp))[:, None]
    return base * (1 - white) + 0.9 * white


def _brick(base, half, p_local, face, fp):
    coord = torch.where(face == 0, p_local[:, 1], p_local[:, 0])
    height = p_local[:, 2] + half[:, 2]
    row = torch.floor(height / 0.08)
    brick_u = torch.remainder(coord + 0.11 * torch.remainder(row, 2.0), 0.22)
    mortar = torch.maximum(_line(torch.remainder(height, 0.08) - 0.04, 0.01, fp), _line(brick_u - 0.11, 0.01, fp))
    mortar = (mortar * fade(0.08, fp))[:, None]
    return base * (1 - 0.3 * mortar) + 0.25 * mortar


def object_albedo(prims: W.Primitives, ids: torch.Tensor, p_world: torch.Tensor, normal: torch.Tensor,
                  p_local: torch.Tensor, face: torch.Tensor, fp: torch.Tensor) -> torch.Tensor:
    """Return the (N, 3) albedo of hits on primitives ``ids`` (world and local hit points, normals, face axes,
    pixel footprints in metres)."""
    mat = prims.material[ids]
    base = prims.color[ids]
    u, v = plane_coords(p_world, normal)
    n_mid, n_fine = noise2_octaves(u, v, (1.5, 0.25), (7, 8))[:, :, None]
    f_fine = fade(0.25, fp)[:, None]
    out = base * (0.85 + 0.3 * n_mid + 0.3 * f_fine * (n_fine - 0.5))
    for material in torch.unique(mat).tolist():
        sel = (mat == material).nonzero().squeeze(1)
        b, h, q, pl, fc, f = base[sel], prims.half[ids[sel]], prims.param[ids[sel]], p_local[sel], face[sel], fp[sel]
        if material == W.FACADE:
            out[sel] = _facade(out[sel], h, q, pl, fc, f)
        elif material == W.FOLIAGE:
            leaf = noise2(u[sel] + 0.37 * p_world[sel, 2], v[sel], 0.4, 9)[:, None]
            out[sel] = b * (0.45 + leaf * (0.5 + 0.5 * fade(0.4, f)[:, None]))
        elif material == W.BARK:
            out[sel] = b * (0.6 + 0.8 * noise2(u[sel] * 4.0, v[sel] * 0.5, 1.0, 10)[:, None])
        elif material == W.CAR_PAINT:
            wheel = (pl[:, 2] < -h[:, 2] * 0.35).to(b.dtype)[:, None]
            out[sel] = out[sel] * (1 - wheel) + 0.06 * wheel
        elif material == W.GLASS:
            out[sel] = torch.where((fc == 2)[:, None], b * 2.0, 0.10 + 0.15 * b + 0.1 * n_mid[sel])
        elif material == W.SIGN:
            out[sel] = _sign(b, h, q, pl, f)
        elif material == W.FENCE:
            coord = torch.where(fc == 0, pl[:, 1], pl[:, 0])
            bar = _line(torch.remainder(coord, 0.15) - 0.075, 0.03, f) * fade(0.15, f)
            out[sel] = out[sel] * (0.7 + 0.6 * bar[:, None])
        elif material == W.BRICK:
            out[sel] = _brick(out[sel], h, pl, fc, f)
    return out.clamp(0, 1)


def shade(albedo: torch.Tensor, normal: torch.Tensor, light: Lighting, shadow: torch.Tensor | None = None,
          ambient: torch.Tensor | None = None):
    """Return the (N, 3) colour of surfaces: albedo × (hemispheric ambient · unoccluded share ``ambient`` (N,)
    + sun · max(0, n·s) · unshadowed)."""
    dev, dt = albedo.device, albedo.dtype
    sun = torch.tensor(light.sun_dir, device=dev, dtype=dt)
    lam = (normal @ sun).clamp_min(0)
    if shadow is not None:
        lam = lam * (1 - shadow)
    amb = torch.tensor(light.ambient_rgb, device=dev, dtype=dt) * (0.8 + 0.2 * normal[:, 2:3])
    if ambient is not None:
        amb = amb * ambient[:, None]
    return albedo * (amb + lam[:, None] * torch.tensor(light.sun_rgb, device=dev, dtype=dt))
