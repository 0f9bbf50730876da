"""Street furniture along the road grid: lights, trees, parked cars, traffic lights, gantries, overpasses, and the
cars in the lanes and the people on the sidewalks.

Everything is placed in road coordinates (``along`` the road, ``across`` from its centre line) and mapped
to the world by :class:`_Road`, so one function serves roads along x and along y.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city.world import (
    CAR_COLORS,
    CAR_PAINT,
    CONCRETE,
    GLASS,
    METAL,
    SIGN,
    Closure,
    PrimitiveList,
    RoadGrid,
    WorldConfig,
    lane_centre_offset,
    one_instance,
    tree,
)


class _Road:
    """One road of the grid: maps (along, across, z) boxes to world boxes."""

    def __init__(self, along_y: bool, centre: float, half: float, sidewalk: float,
                 crossings: list[tuple[float, float]], closed: list[tuple[float, float]] = ()) -> None:
        self.along_y, self.centre, self.half, self.sidewalk = along_y, centre, half, sidewalk
        self.crossings = crossings  # (centre, half extent incl. sidewalk) of the crossing roads
        self.closed = list(closed)  # (lo, hi) along the road of the buildings across it

    def near_crossing(self, along: float, margin: float) -> bool:
        """Return True near a crossing road or inside (or within ``margin`` of) a building across this one."""
        return any(abs(along - c) < h + margin for c, h in self.crossings) or \
            any(lo - margin < along < hi + margin for lo, hi in self.closed)

    def place(self, along: float, across: float, z: float, yaw: float) -> tuple[tuple[float, float, float], float]:
        """Return the world centre and yaw of a primitive at (along, across, z) turned by ``yaw`` from the road."""
        if self.along_y:
            return (self.centre + across, along, z), np.pi / 2 + yaw
        return (along, self.centre + across, z), yaw

    def box(self, prims: PrimitiveList, along, across, z, h_along, h_across, h_z, class_id, material, color,
            yaw: float = 0.0, param: float = 0.0) -> None:
        center, world_yaw = self.place(along, across, z, yaw)
        prims.box(center, (h_along, h_across, h_z), class_id, material, color, yaw=world_yaw, param=param)

    def ellipsoid(self, prims: PrimitiveList, along, across, z, h_along, h_across, h_z, class_id, material, color,
                  yaw: float = 0.0) -> None:
        """Append an ellipsoid placed as :meth:`box` places a box."""
        center, world_yaw = self.place(along, across, z, yaw)
        prims.ellipsoid(center, (h_along, h_across, h_z), class_id, material, color, yaw=world_yaw)

    def offset(self, yaw: float, u: float, v: float) -> tuple[float, float]:
        """Return the (along, across) offset of the point (u, v) in the own axes of a primitive placed with ``yaw``
        by :meth:`box` (on a road along y the box's yaw is turned by a quarter, which mirrors ``across``)."""
        c, s = np.cos(yaw), np.sin(yaw)
        along, across = c * u - s * v, s * u + c * v
        return along, (-across if self.along_y else across)

    def xy(self, along: float, across: float) -> tuple[float, float]:
        return (self.centre + across, along) if self.along_y else (along, self.centre + across)


# A parked car's wheels (car_wheels): radius, half width, and the axles' distance in from the body's ends.
WHEEL_RADIUS_M, WHEEL_HALF_WIDTH_M, WHEEL_INSET_M = 0.32, 0.11, 0.85
TYRE = np.full(3, 0.05)


@one_instance
def _car(prims: PrimitiveList, rng: np.random.Generator, road: _Road, along: float, across: float,
         wheels: bool = False, heading: float = 0.0) -> None:
    """Append a car at (along, across): facing along the road (``heading`` +1), against it (-1), or either way at
    random (0, a parked car)."""
    length, width = rng.uniform(3.8, 4.8), rng.uniform(1.65, 1.9)
    body_h, cabin_h = rng.uniform(0.55, 0.8), rng.uniform(0.45, 0.65)
    clearance = 0.25
    # The jitter is drawn before the direction, as in the cities made before ``heading`` existed.
    jitter = rng.normal(0.0, 0.03)
    reverse = rng.random() < 0.5 if heading == 0 else heading < 0
    yaw = jitter + (np.pi if reverse else 0.0)
    paint = CAR_COLORS[rng.integers(len(CAR_COLORS))]
    road.box(prims, along, across, clearance + body_h / 2, length / 2, width / 2, body_h / 2, C.CAR, CAR_PAINT,
             paint, yaw=yaw)
    cabin_len = length * rng.uniform(0.45, 0.6)
    road.box(prims, along, across, clearance + body_h + cabin_h / 2, cabin_len / 2, width / 2 - 0.1, cabin_h / 2,
             C.CAR, GLASS, paint * 0.5, yaw=yaw)
    if wheels:
        for a in (-1.0, 1.0):
            for b in (-1.0, 1.0):
                du, dv = road.offset(yaw, a * (length / 2 - WHEEL_INSET_M), b * (width / 2 - WHEEL_HALF_WIDTH_M - 0.01))
                road.ellipsoid(prims, along + du, across + dv, WHEEL_RADIUS_M, WHEEL_RADIUS_M, WHEEL_HALF_WIDTH_M,
                               WHEEL_RADIUS_M, C.CAR, METAL, TYRE, yaw=yaw)


@one_instance
def _street_light(prims: PrimitiveList, rng: np.random.Generator, road: _Road, along: float, side: float) -> None:
    height = rng.uniform(6.0, 8.5)
    grey = np.full(3, rng.uniform(0.35, 0.55))
    across = side * (road.half + 0.5)
    road.box(prims, along, across, height / 2, 0.09, 0.09, height / 2, C.POLE, METAL, grey)
    arm = rng.uniform(1.2, 2.5)
    road.box(prims, along, across - side * arm / 2, height - 0.1, 0.05, arm / 2, 0.05, C.OVERHEAD, METAL, grey)
    road.box(prims, along, across - side * arm, height - 0.25, 0.3, 0.18, 0.1, C.OVERHEAD, METAL, grey * 0.6)


@one_instance
def _gantry(prims: PrimitiveList, rng: np.random.Generator, road: _Road, along: float) -> None:
    span = road.half + 0.6
    height = rng.uniform(6.0, 7.0)
    grey = np.full(3, rng.uniform(0.45, 0.6))
    for side in (-1.0, 1.0):
        road.box(prims, along, side * span, height / 2, 0.15, 0.15, height / 2, C.POLE, METAL, grey)
    road.box(prims, along, 0.0, height - 0.2, 0.15, span, 0.15, C.OVERHEAD, METAL, grey)
    n_signs = int(rng.integers(1, 3))
    green = np.array((0.05, 0.35, 0.18)) if rng.random() < 0.7 else np.array((0.08, 0.18, 0.50))
    for k in range(n_signs):
        across = (k - (n_signs - 1) / 2) * 3.6
        road.box(prims, along + 0.2, across, height - 1.0, 0.05, 1.6, 0.75, C.OVERHEAD, SIGN, green,
                 param=float(rng.integers(0, 1000)))


@one_instance
def _overpass(prims: PrimitiveList, rng: np.random.Generator, road: _Road, along: float) -> None:
    under = rng.uniform(5.5, 7.0)
    thick = rng.uniform(0.9, 1.5)
    width = rng.uniform(7.0, 12.0)
    span = road.half + road.sidewalk + rng.uniform(4.0, 10.0)
    concrete = np.full(3, rng.uniform(0.55, 0.7)) * np.array((1.0, 0.98, 0.94))
    road.box(prims, along, 0.0, under + thick / 2, width / 2, span, thick / 2, C.OVERHEAD, CONCRETE, concrete,
             param=float(rng.integers(0, 1000)))
    for side in (-1.0, 1.0):
        for k in (-1.0, 1.0):
            road.box(prims, along + k * (width / 2 - 0.8), side * (road.half + road.sidewalk / 2), under / 2,
                     0.45, 0.45, under / 2, C.POLE, CONCRETE, concrete * 0.95)


@one_instance
def _traffic_light(prims: PrimitiveList, rng: np.random.Generator, x: float, y: float) -> None:
    height = rng.uniform(3.5, 4.5)
    dark = np.full(3, 0.18)
    prims.box((x, y, height / 2), (0.07, 0.07, height / 2), C.POLE, METAL, dark)
    prims.box((x, y, height + 0.45), (0.18, 0.18, 0.45), C.OVERHEAD, METAL, dark * 0.6)


def _roads(roads: RoadGrid, closures: tuple[Closure, ...] = ()) -> list[_Road]:
    out = []
    ys = [(float(c), float(h + s)) for c, h, s in zip(roads.y_m, roads.y_half_m, roads.y_sidewalk_m)]
    xs = [(float(c), float(h + s)) for c, h, s in zip(roads.x_m, roads.x_half_m, roads.x_sidewalk_m)]
    for along_y, lines, crossing in ((True, zip(roads.x_m, roads.x_half_m, roads.x_sidewalk_m), ys),
                                     (False, zip(roads.y_m, roads.y_half_m, roads.y_sidewalk_m), xs)):
        for i, (c, h, s) in enumerate(lines):
            closed = [(b.lo, b.hi) for b in closures if b.along_y == along_y and b.road == i]
            out.append(_Road(along_y, float(c), float(h), float(s), crossing, closed))
    return out


def _slots(rng: np.random.Generator, road: _Road, lo: float, hi: float, first: float, step: tuple[float, float],
           margin: float, p: float) -> Iterator[float]:
    """Walk ``road`` from ``lo`` (plus a uniform draw up to ``first``) to ``hi`` in uniform ``step`` strides and
    yield each slot farther than ``margin`` from its crossings and closed stretches that is taken, with
    probability ``p``.

    The caller builds its prop between two strides, so the random draws come in the order the cities were
    generated with: start; then per slot "taken?" (only clear of the crossings), the prop's own draws, the stride.
    """
    along = lo + rng.uniform(0, first)
    while along < hi:
        if not road.near_crossing(along, margin) and rng.random() < p:
            yield along
        along += rng.uniform(*step)


def street_props(prims: PrimitiveList, rng: np.random.Generator, roads: RoadGrid, cfg: WorldConfig,
                 closures: tuple[Closure, ...] = ()) -> None:
    """Append the street furniture of every road of ``roads`` to ``prims``, none inside a closed stretch."""
    lo, hi = -cfg.size_m / 2, cfg.size_m / 2
    for road in _roads(roads, closures):
        # Parked cars in the parking strips on both sides.
        if cfg.parking_width_m > 1.5:
            for side in (-1.0, 1.0):
                for along in _slots(rng, road, lo, hi, 6.0, (5.8, 7.5), 4.0, cfg.parked_car_density):
                    _car(prims, rng, road, along, side * (road.half - cfg.parking_width_m / 2 + 0.1), cfg.car_wheels)
        # Street lights, alternating sides.
        along, side = lo + rng.uniform(0, 20), 1.0
        while along < hi:
            if not road.near_crossing(along, 2.0):
                _street_light(prims, rng, road, along, side)
            side = -side if rng.random() < 0.7 else side
            along += rng.uniform(22.0, 40.0)
        # Street trees in the sidewalk, if the road has them.
        if rng.random() < cfg.street_tree_density and road.sidewalk > 2.5:
            for side in (-1.0, 1.0):
                for along in _slots(rng, road, lo, hi, 10.0, (8.0, 16.0), 3.0, 0.8):
                    tree(prims, rng, *road.xy(along, side * (road.half + road.sidewalk * 0.6)))
        # Horizontal structures above the road.
        for _ in range(rng.poisson(cfg.overhead_per_km * cfg.size_m / 1000.0)):
            along = rng.uniform(lo + 20, hi - 20)
            if road.near_crossing(along, 8.0):
                continue
            (_gantry if rng.random() < 0.6 else _overpass)(prims, rng, road, along)
    for xc, xh in zip(roads.x_m, roads.x_half_m):
        for yc, yh in zip(roads.y_m, roads.y_half_m):
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    if rng.random() < 0.35:
                        _traffic_light(prims, rng, xc + sx * (xh + 0.5), yc + sy * (yh + 0.5))


def lane_cars(prims: PrimitiveList, rng: np.random.Generator, roads: RoadGrid, cfg: WorldConfig,
              closures: tuple[Closure, ...] = ()) -> None:
    """Append cars standing in the driving lanes of every road of ``roads``: each lane, both directions, has a
    slot every 6-9 m, away from the crossings and closed stretches, which holds a car heading the lane's way with
    probability ``cfg.lane_car_density`` (lanes as :mod:`~fcndepth.virtual_city.trajectory` drives them:
    :func:`~fcndepth.virtual_city.world.lane_centre_offset`)."""
    lo, hi = -cfg.size_m / 2, cfg.size_m / 2
    lanes = [*roads.x_lanes, *roads.y_lanes]
    for road, n_lanes in zip(_roads(roads, closures), lanes):
        for sign in (1.0, -1.0):
            for lane in range(int(n_lanes)):
                across = lane_centre_offset(lane, roads.lane_width_m, road.along_y, sign)
                for along in _slots(rng, road, lo, hi, 9.0, (6.0, 9.0), 4.0, cfg.lane_car_density):
                    _car(prims, rng, road, along, across, cfg.car_wheels, heading=sign)


# A person's clothes and skin (linear albedo): dark to bright tops, mostly dark trousers; light to dark skin.
CLOTHES = np.array([
    (0.05, 0.05, 0.06), (0.12, 0.14, 0.22), (0.55, 0.55, 0.56), (0.70, 0.12, 0.10), (0.85, 0.85, 0.82),
    (0.20, 0.32, 0.55), (0.30, 0.40, 0.22), (0.75, 0.55, 0.20), (0.35, 0.22, 0.15),
])
TROUSERS = np.array([(0.06, 0.06, 0.08), (0.10, 0.14, 0.26), (0.22, 0.20, 0.18), (0.40, 0.38, 0.33)])
SKIN = np.array([(0.80, 0.60, 0.48), (0.62, 0.44, 0.32), (0.40, 0.26, 0.18), (0.22, 0.14, 0.10)])
# A person's height (m) and the shares of it that the legs and the torso take.
PERSON_HEIGHT_M, LEG_SHARE, TORSO_SHARE = (1.5, 1.95), 0.47, 0.35


@one_instance
def _person(prims: PrimitiveList, rng: np.random.Generator, road: _Road, along: float, across: float) -> None:
    """Append a person at (along, across) facing along the road either way: legs (one box, wider when
    walking), torso and head, ``PERSON_HEIGHT_M`` tall."""
    height = rng.uniform(*PERSON_HEIGHT_M)
    yaw = rng.normal(0.0, 0.25) + (np.pi if rng.random() < 0.5 else 0.0)
    stride = rng.uniform(0.08, 0.3)  # half the legs' extent along the walk: standing to mid-stride
    legs, torso = LEG_SHARE * height, TORSO_SHARE * height
    shoulders = rng.uniform(0.19, 0.25)
    top, trousers = CLOTHES[rng.integers(len(CLOTHES))], TROUSERS[rng.integers(len(TROUSERS))]
    skin = SKIN[rng.integers(len(SKIN))]
    road.box(prims, along, across, legs / 2, stride, shoulders * 0.75, legs / 2, C.PERSON, CONCRETE, trousers,
             yaw=yaw)
    road.box(prims, along, across, legs + torso / 2, 0.13, shoulders, torso / 2, C.PERSON, CONCRETE, top, yaw=yaw)
    head = (height - legs - torso) / 2
    road.ellipsoid(prims, along, across, height - head, head * 0.8, head * 0.8, head, C.PERSON, CONCRETE, skin,
                   yaw=yaw)


def pedestrians(prims: PrimitiveList, rng: np.random.Generator, roads: RoadGrid, cfg: WorldConfig,
                closures: tuple[Closure, ...] = ()) -> None:
    """Append people on the sidewalks of every road of ``roads``: each side has a slot every 3-8 m, away from the
    crossings and closed stretches, which holds a person (:func:`_person`) with probability
    ``cfg.pedestrian_density``, anywhere across the sidewalk but its outer 0.4 m."""
    lo, hi = -cfg.size_m / 2, cfg.size_m / 2
    for road in _roads(roads, closures):
        for side in (-1.0, 1.0):
            for along in _slots(rng, road, lo, hi, 8.0, (3.0, 8.0), 2.0, cfg.pedestrian_density):
                inward = rng.uniform(0.4, max(0.4, road.sidewalk - 0.4))
                _person(prims, rng, road, along, side * (road.half + inward))
