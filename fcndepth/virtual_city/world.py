"""A procedural city from an integer seed: a road grid, blocks of buildings, parks, street furniture.

World frame: x east, y north, z up, metres, ground at z = 0. Every object is a primitive of the table in
:class:`Primitives`: a box or an ellipsoid with a centre, half extents along its own axes and a yaw about
z. Roads, sidewalks and grass are not primitives; they are textures of the ground plane computed from the
road grid in :class:`RoadGrid`. The street furniture is placed by :mod:`fcndepth.virtual_city.props`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch

from fcndepth.errors import ConfigError
from fcndepth.virtual_city import classes as C

BOX = 0
ELLIPSOID = 1

# Materials: how the shader textures a primitive (fcndepth/virtual_city/shading.py).
FACADE, CONCRETE, METAL, BARK, FOLIAGE, CAR_PAINT, GLASS, SIGN, FENCE, BRICK, ROOF = range(11)

FACADE_COLORS = np.array([
    (0.78, 0.72, 0.62), (0.62, 0.60, 0.58), (0.58, 0.34, 0.26), (0.84, 0.82, 0.78), (0.50, 0.42, 0.36),
    (0.66, 0.70, 0.74), (0.72, 0.60, 0.44), (0.45, 0.45, 0.48), (0.80, 0.76, 0.70), (0.55, 0.50, 0.40),
])
CAR_COLORS = np.array([
    (0.75, 0.75, 0.77), (0.08, 0.08, 0.09), (0.92, 0.92, 0.92), (0.55, 0.08, 0.08), (0.12, 0.20, 0.45),
    (0.40, 0.42, 0.45), (0.60, 0.58, 0.50), (0.15, 0.30, 0.18),
])


@dataclass
class WorldConfig:
    """Parameters of the city generator (part of the dataset's config hash).

    Args:
        size_m: side of the square city, centred on the origin.
        block_m: (min, max) side of a city block between road centre lines' kerbs.
        lanes_per_direction: (min, max) lanes each way.
        lane_width_m: width of one lane.
        parking_width_m: width of the parking strip on each side of a road.
        sidewalk_m: (min, max) sidewalk width.
        building_height_m: (median, max) of the log-normal building height.
        park_fraction: share of blocks that are parks (trees, walls, fences) instead of buildings.
        parked_car_density: probability that a parking slot holds a car.
        street_tree_density: probability that a street-tree slot holds a tree.
        overhead_per_km: overpasses and sign gantries per km of road.
        closed_street_fraction: share of road segments (between two neighbouring crossings) closed by a
            building across the whole street, kerb to kerb and over both sidewalks: a dead end or a T-junction,
            so that a driving camera can face a façade ahead. 0 draws nothing (the city of older versions).
        approach_fraction: share of car sequences that drive towards such a closed end and stop 4-30 m short
            of its façade (only where the city has one).
        car_wheels: give every parked car four wheels (dark ellipsoids below its body, part of the car), so that
            the road shows between them under the body; false: the body alone. Drawn from the car's own size, so
            the rest of the city is the same either way.
        lane_car_density: probability that a slot of a driving lane (one every 6-9 m, both directions, away
            from the crossings) holds a car standing in it, heading the lane's way: the traffic ahead and
            oncoming that a driving camera sees (:func:`~fcndepth.virtual_city.props.lane_cars`). 0 draws nothing
            (the city of older versions); car paths keep clear of these cars (``trajectory.collides``).
        pedestrian_density: probability that a slot of a sidewalk (one every 3-8 m on each side of every road,
            away from the crossings) holds a person standing or walking there, facing along the road
            (:func:`~fcndepth.virtual_city.props.pedestrians`; class ``person``). 0 draws nothing (the city of
            older versions).
    """

    size_m: float = 640.0
    block_m: tuple[float, float] = (45.0, 95.0)
    lanes_per_direction: tuple[int, int] = (1, 2)
    lane_width_m: float = 3.5
    parking_width_m: float = 2.3
    sidewalk_m: tuple[float, float] = (2.5, 4.5)
    building_height_m: tuple[float, float] = (12.0, 60.0)
    park_fraction: float = 0.2
    parked_car_density: float = 0.55
    street_tree_density: float = 0.7
    overhead_per_km: float = 1.5
    closed_street_fraction: float = 0.0
    approach_fraction: float = 0.0
    car_wheels: bool = False
    lane_car_density: float = 0.0
    pedestrian_density: float = 0.0

    def __post_init__(self) -> None:
        self.block_m = tuple(float(v) for v in self.block_m)
        self.lanes_per_direction = tuple(int(v) for v in self.lanes_per_direction)
        self.sidewalk_m = tuple(float(v) for v in self.sidewalk_m)
        self.building_height_m = tuple(float(v) for v in self.building_height_m)
        checks = [
            ("size_m", self.size_m >= 100.0, "at least 100"),
            ("block_m", len(self.block_m) == 2 and 20.0 <= self.block_m[0] <= self.block_m[1], "(min, max), min >= 20"),
            ("lanes_per_direction", len(self.lanes_per_direction) == 2
             and 1 <= self.lanes_per_direction[0] <= self.lanes_per_direction[1] <= 4, "(min, max) within 1..4"),
            ("lane_width_m", 2.0 <= self.lane_width_m <= 6.0, "within 2..6"),
            ("parking_width_m", 0.0 <= self.parking_width_m <= 4.0, "within 0..4"),
            ("sidewalk_m", len(self.sidewalk_m) == 2 and 0.5 <= self.sidewalk_m[0] <= self.sidewalk_m[1], "(min, max)"),
            ("building_height_m", len(self.building_height_m) == 2
             and 3.0 <= self.building_height_m[0] <= self.building_height_m[1], "(median, max), median >= 3"),
            ("park_fraction", 0.0 <= self.park_fraction <= 1.0, "within [0, 1]"),
            ("parked_car_density", 0.0 <= self.parked_car_density <= 1.0, "within [0, 1]"),
            ("street_tree_density", 0.0 <= self.street_tree_density <= 1.0, "within [0, 1]"),
            ("overhead_per_km", 0.0 <= self.overhead_per_km <= 50.0, "within [0, 50]"),
            ("closed_street_fraction", 0.0 <= self.closed_street_fraction <= 1.0, "within [0, 1]"),
            ("approach_fraction", 0.0 <= self.approach_fraction <= 1.0, "within [0, 1]"),
            ("lane_car_density", 0.0 <= self.lane_car_density <= 1.0, "within [0, 1]"),
            ("pedestrian_density", 0.0 <= self.pedestrian_density <= 1.0, "within [0, 1]"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ConfigError(f"world.{name}: expected {expected}, got {getattr(self, name)!r}")


@dataclass
class RoadGrid:
    """Road centre lines of the grid: roads along y at ``x_m`` and roads along x at ``y_m``.

    Each road has a half width (kerb to centre line) ``*_half_m`` (lanes plus parking) and a lane count
    each way; sidewalks of ``*_sidewalk_m`` run outside both kerbs.
    """

    x_m: np.ndarray
    x_half_m: np.ndarray
    x_lanes: np.ndarray
    x_sidewalk_m: np.ndarray
    y_m: np.ndarray
    y_half_m: np.ndarray
    y_lanes: np.ndarray
    y_sidewalk_m: np.ndarray
    lane_width_m: float
    parking_width_m: float


class PrimitiveList:
    """Collects primitives while a world is generated; :meth:`freeze` turns them into tensors."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []
        self._instances = 0
        self._group: int | None = None

    @contextmanager
    def instance(self) -> Iterator[None]:
        """Give every primitive added inside the block one instance id (a car's body and cabin, a tree's parts).

        Outside such a block each primitive is an instance of its own; a block inside another adds to the outer
        one. Ids count from 1 in the order objects are added (0 is left for the ground and the sky in the
        renderer's instance image).
        """
        outer = self._group
        if outer is None:
            self._instances += 1
            self._group = self._instances
        try:
            yield
        finally:
            self._group = outer

    def add(self, kind: int, center, half, yaw: float, class_id: int, material: int, color, param: float = 0.0):
        """Append one primitive (centre and half extents in metres, yaw in radians, colour RGB in [0, 1])."""
        if self._group is None:
            self._instances += 1
        instance = self._instances if self._group is None else self._group
        self.rows.append((kind, *map(float, center), *map(float, half), float(yaw), class_id, material,
                          *map(float, color), float(param), instance))

    def box(self, center, half, class_id: int, material: int, color, yaw: float = 0.0, param: float = 0.0):
        """Append a box (see :meth:`add`)."""
        self.add(BOX, center, half, yaw, class_id, material, color, param)

    def ellipsoid(self, center, half, class_id: int, material: int, color, yaw: float = 0.0, param: float = 0.0):
        """Append an ellipsoid (see :meth:`add`)."""
        self.add(ELLIPSOID, center, half, yaw, class_id, material, color, param)

    def freeze(self) -> Primitives:
        """Return the collected primitives as a :class:`Primitives` table, boxes first."""
        arr = np.array(self.rows, dtype=np.float64).reshape(-1, 15)
        arr = arr[np.argsort(arr[:, 0], kind="stable")]
        f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
        return Primitives(
            kind=torch.from_numpy(arr[:, 0].astype(np.int64)),
            center=f32(arr[:, 1:4]), half=f32(arr[:, 4:7]), yaw=f32(arr[:, 7]),
            class_id=torch.from_numpy(arr[:, 8].astype(np.int64)),
            material=torch.from_numpy(arr[:, 9].astype(np.int64)),
            color=f32(arr[:, 10:13]), param=f32(arr[:, 13]),
            instance=torch.from_numpy(arr[:, 14].astype(np.int64)),
        )


def one_instance(build: Callable[..., None]) -> Callable[..., None]:
    """Return ``build(prims, ...)`` wrapped so that everything it adds to ``prims`` is one instance."""

    @functools.wraps(build)
    def wrapper(prims: PrimitiveList, *args, **kwargs) -> None:
        with prims.instance():
            build(prims, *args, **kwargs)

    return wrapper


@dataclass
class Primitives:
    """The object table: P primitives, boxes first then ellipsoids.

    ``instance`` names the object a primitive belongs to (>= 1; the parts of one car or tree share it).

    Shape:
        kind, class_id, material, instance: (P,) int64; center, half, color: (P, 3) float32; yaw, param: (P,)
        float32.
    """

    kind: torch.Tensor
    center: torch.Tensor
    half: torch.Tensor
    yaw: torch.Tensor
    class_id: torch.Tensor
    material: torch.Tensor
    color: torch.Tensor
    param: torch.Tensor
    instance: torch.Tensor

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def num_boxes(self) -> int:
        """Return the number of boxes (they come first)."""
        return int((self.kind == BOX).sum())

    def to(self, device: torch.device) -> Primitives:
        """Return the table on ``device``."""
        return Primitives(**{k: getattr(self, k).to(device) for k in self.__dataclass_fields__})

    def contains(self, points: torch.Tensor, margin_m: float = 0.0) -> torch.Tensor:
        """Return an (N,) bool mask of ``points`` (N, 3) lying inside some primitive grown by ``margin_m``."""
        local = points[:, None, :] - self.center[None]
        c, s = torch.cos(self.yaw)[None], torch.sin(self.yaw)[None]
        lx = c * local[..., 0] + s * local[..., 1]
        ly = -s * local[..., 0] + c * local[..., 1]
        half = self.half[None] + margin_m
        inside = (lx.abs() <= half[..., 0]) & (ly.abs() <= half[..., 1]) & (local[..., 2].abs() <= half[..., 2])
        return inside.any(1)


@dataclass(frozen=True)
class Closure:
    """A building across a street: road ``road`` of the roads along y (``along_y``) or along x, closed between
    ``lo`` and ``hi`` along it (metres, world y or x), kerb to kerb and over both sidewalks."""

    along_y: bool
    road: int
    lo: float
    hi: float


@dataclass
class World:
    """A generated city: its primitives, its road grid, its closed streets, the seed that made it."""

    seed: int
    config: WorldConfig
    prims: Primitives
    roads: RoadGrid
    closures: tuple[Closure, ...] = ()


def lane_centre_offset(lane: int, lane_width_m: float, along_y: bool, sign: float) -> float:
    """Return the across-road offset of lane ``lane`` (0 nearest the centre line) for a car heading ``sign`` (+1:
    towards +y on a road along y, towards +x on one along x) under right-hand traffic."""
    return (sign if along_y else -sign) * (lane + 0.5) * lane_width_m


def _road_lines(rng: np.random.Generator, cfg: WorldConfig) -> tuple[np.ndarray, ...]:
    """Return (centres, half widths, lanes, sidewalks) of parallel roads spanning the city."""
    half_size = cfg.size_m / 2
    road_max = 2 * (cfg.lanes_per_direction[1] * cfg.lane_width_m + cfg.parking_width_m)
    pos = [-half_size + rng.uniform(0.0, cfg.block_m[1] / 2)]
    while pos[-1] < half_size:
        pos.append(pos[-1] + rng.uniform(*cfg.block_m) + road_max + 2 * cfg.sidewalk_m[1])
    centres = np.array(pos)
    lanes = rng.integers(cfg.lanes_per_direction[0], cfg.lanes_per_direction[1] + 1, len(centres))
    half = lanes * cfg.lane_width_m + cfg.parking_width_m
    sidewalk = rng.uniform(*cfg.sidewalk_m, len(centres))
    return centres, half, lanes, sidewalk


def make_road_grid(rng: np.random.Generator, cfg: WorldConfig) -> RoadGrid:
    """Return a jittered Manhattan grid of roads covering the city."""
    xs, xh, xl, xw = _road_lines(rng, cfg)
    ys, yh, yl, yw = _road_lines(rng, cfg)
    return RoadGrid(xs, xh, xl, xw, ys, yh, yl, yw, cfg.lane_width_m, cfg.parking_width_m)


def _building(prims: PrimitiveList, rng: np.random.Generator, x0, x1, y0, y1, cfg: WorldConfig) -> None:
    median, hmax = cfg.building_height_m
    height = float(np.clip(rng.lognormal(np.log(median), 0.5), 4.0, hmax))
    color = FACADE_COLORS[rng.integers(len(FACADE_COLORS))] * rng.uniform(0.85, 1.1)
    # param packs the window layout: floor height (3-4 m) and window column spacing (2-4 m).
    param = float(rng.integers(0, 1000))
    prims.box(((x0 + x1) / 2, (y0 + y1) / 2, height / 2), ((x1 - x0) / 2, (y1 - y0) / 2, height / 2),
              C.BUILDING, FACADE, np.clip(color, 0, 1), param=param)


def _building_block(prims: PrimitiveList, rng: np.random.Generator, bx0, bx1, by0, by1, cfg: WorldConfig) -> None:
    """Fill a block's perimeter with buildings of varied widths, depths and set-backs."""
    depth_max = min(25.0, (by1 - by0) / 2, (bx1 - bx0) / 2)
    for side in range(4):
        horizontal = side in (0, 1)
        lo, hi = (bx0, bx1) if horizontal else (by0 + depth_max, by1 - depth_max)
        pos = lo
        while pos < hi - 4.0:
            width = min(rng.uniform(9.0, 30.0), hi - pos)
            if rng.random() < 0.12:  # a gap between buildings (an alley, a yard)
                pos += width
                continue
            setback = rng.uniform(0.0, 2.5) if rng.random() < 0.5 else 0.0
            depth = rng.uniform(10.0, max(10.5, depth_max))
            a, b = pos + 0.2, pos + width - 0.2
            if side == 0:
                _building(prims, rng, a, b, by0 + setback, by0 + setback + depth, cfg)
            elif side == 1:
                _building(prims, rng, a, b, by1 - setback - depth, by1 - setback, cfg)
            elif side == 2:
                _building(prims, rng, bx0 + setback, bx0 + setback + depth, a, b, cfg)
            else:
                _building(prims, rng, bx1 - setback - depth, bx1 - setback, a, b, cfg)
            pos += width


@one_instance
def tree(prims: PrimitiveList, rng: np.random.Generator, x: float, y: float, low_branch: bool = False) -> None:
    """Append a tree at (x, y): trunk box, ellipsoid crown, optionally a low horizontal branch."""
    trunk_h = rng.uniform(2.5, 4.5)
    trunk_r = rng.uniform(0.12, 0.25)
    bark = np.array((0.30, 0.22, 0.16)) * rng.uniform(0.8, 1.2)
    prims.box((x, y, trunk_h / 2), (trunk_r, trunk_r, trunk_h / 2), C.TREE, BARK, bark, yaw=rng.uniform(0, np.pi))
    r_xy, r_z = rng.uniform(1.6, 3.5), rng.uniform(1.5, 3.0)
    leaf = np.array((0.22, 0.36, 0.14)) * rng.uniform(0.75, 1.25)
    prims.ellipsoid((x, y, trunk_h + r_z * 0.6), (r_xy, r_xy * rng.uniform(0.8, 1.0), r_z), C.TREE, FOLIAGE,
                    np.clip(leaf, 0, 1), yaw=rng.uniform(0, np.pi), param=float(rng.integers(0, 1000)))
    if low_branch:
        length = rng.uniform(1.5, 3.0)
        yaw = rng.uniform(0, 2 * np.pi)
        z = rng.uniform(2.0, trunk_h)
        prims.box((x + np.cos(yaw) * length / 2, y + np.sin(yaw) * length / 2, z), (length / 2, 0.07, 0.07),
                  C.TREE, BARK, bark, yaw=yaw)


def _park_block(prims: PrimitiveList, rng: np.random.Generator, bx0, bx1, by0, by1) -> None:
    """Scatter trees in a block and fence or wall some of its sides."""
    area = (bx1 - bx0) * (by1 - by0)
    for _ in range(int(area / rng.uniform(120.0, 300.0))):
        tree(prims, rng, rng.uniform(bx0 + 2, bx1 - 2), rng.uniform(by0 + 2, by1 - 2), low_branch=rng.random() < 0.3)
    for side in range(4):
        if rng.random() < 0.5:
            continue
        is_wall = rng.random() < 0.5
        height = rng.uniform(1.0, 2.5) if is_wall else rng.uniform(1.0, 1.8)
        thick = 0.15 if is_wall else 0.04
        mat, color = (BRICK, np.array((0.62, 0.36, 0.28)) * rng.uniform(0.8, 1.2)) if is_wall else \
            (FENCE, np.array((0.35, 0.36, 0.34)) * rng.uniform(0.8, 1.3))
        if side < 2:
            y = by0 + 0.5 if side == 0 else by1 - 0.5
            prims.box(((bx0 + bx1) / 2, y, height / 2), ((bx1 - bx0) / 2 - 1.0, thick, height / 2),
                      C.WALL, mat, np.clip(color, 0, 1))
        else:
            x = bx0 + 0.5 if side == 2 else bx1 - 0.5
            prims.box((x, (by0 + by1) / 2, height / 2), (thick, (by1 - by0) / 2 - 1.0, height / 2),
                      C.WALL, mat, np.clip(color, 0, 1))


def blocks(roads: RoadGrid) -> list[tuple[float, float, float, float]]:
    """Return the (x0, x1, y0, y1) of every block between the sidewalks of neighbouring roads."""
    return [(x0, x1, y0, y1) for x0, x1 in road_segments(roads, along_y=False)
            for y0, y1 in road_segments(roads, along_y=True) if x1 - x0 > 10 and y1 - y0 > 10]


def road_segments(roads: RoadGrid, along_y: bool) -> list[tuple[float, float]]:
    """Return the (lo, hi) stretches of the roads along y (``along_y``) or along x between the sidewalks of
    neighbouring crossing roads: the same for every road of that direction, and the blocks' sides."""
    if along_y:
        cross, half, walk = roads.y_m, roads.y_half_m, roads.y_sidewalk_m
    else:
        cross, half, walk = roads.x_m, roads.x_half_m, roads.x_sidewalk_m
    return [(float(cross[j] + half[j] + walk[j]), float(cross[j + 1] - half[j + 1] - walk[j + 1]))
            for j in range(len(cross) - 1)]


def _closed_streets(prims: PrimitiveList, rng: np.random.Generator, roads: RoadGrid,
                    cfg: WorldConfig) -> tuple[Closure, ...]:
    """Close ``cfg.closed_street_fraction`` of the road segments with a building across the street.

    The building starts at one end of the segment (a T-junction seen from the other end) or anywhere along it
    (a dead end), is 8-20 m deep along the road and spans it kerb to kerb and over both sidewalks, where it
    meets the blocks' own buildings.
    """
    out = []
    for along_y, centres, halves, walks in ((True, roads.x_m, roads.x_half_m, roads.x_sidewalk_m),
                                            (False, roads.y_m, roads.y_half_m, roads.y_sidewalk_m)):
        segments = road_segments(roads, along_y)
        for i, (c, h, w) in enumerate(zip(centres, halves, walks)):
            for lo, hi in segments:
                if hi - lo < 30.0 or rng.random() >= cfg.closed_street_fraction:
                    continue
                depth = rng.uniform(8.0, 20.0)
                where = rng.random()
                a0 = lo if where < 0.35 else hi - depth if where < 0.7 else rng.uniform(lo, hi - depth)
                span = (float(c - h - w), float(c + h + w))
                if along_y:
                    _building(prims, rng, span[0], span[1], a0, a0 + depth, cfg)
                else:
                    _building(prims, rng, a0, a0 + depth, span[0], span[1], cfg)
                out.append(Closure(along_y, i, float(a0), float(a0 + depth)))
    return tuple(out)


def generate_world(seed: int, cfg: WorldConfig | None = None) -> World:
    """Return the city that ``seed`` makes (the same seed and config always give the same city)."""
    from fcndepth.virtual_city.props import lane_cars, pedestrians, street_props

    cfg = cfg or WorldConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7C17]))
    roads = make_road_grid(rng, cfg)
    prims = PrimitiveList()
    for bx0, bx1, by0, by1 in blocks(roads):
        if rng.random() < cfg.park_fraction:
            _park_block(prims, rng, bx0, bx1, by0, by1)
        else:
            _building_block(prims, rng, bx0, bx1, by0, by1, cfg)
    # Nothing is drawn without closed streets, so such a city is the one older versions made.
    closures = _closed_streets(prims, rng, roads, cfg) if cfg.closed_street_fraction > 0 else ()
    street_props(prims, rng, roads, cfg, closures)
    # Drawn last, and not at all at density 0, so that the rest of the city is the same either way.
    if cfg.lane_car_density > 0:
        lane_cars(prims, rng, roads, cfg, closures)
    if cfg.pedestrian_density > 0:
        pedestrians(prims, rng, roads, cfg, closures)
    return World(seed=int(seed), config=cfg, prims=prims.freeze(), roads=roads, closures=closures)
