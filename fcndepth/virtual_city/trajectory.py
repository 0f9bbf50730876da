"""Camera intrinsics and six-degree-of-freedom trajectories: car-like on roads, drone-like off road.

Camera frame (KITTI): x right, y down, z forward. A pose is T_world_cam (4, 4), mapping camera
coordinates to world coordinates. Trajectories are smooth functions of time (seconds), so motion blur can
sample poses between frames. Every trajectory is checked against the city's objects (grown by a margin)
and redrawn when it would pass through one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from fcndepth.virtual_city.world import World, blocks, lane_centre_offset

CAR_HEIGHT_M = 1.65
# With cars standing in the lanes (world.lane_car_density), a car path ends at least this far behind any object
# straight ahead: a KITTI camera sits about 2 m behind its car's front, and a driver stops a few metres short.
CLEAR_AHEAD_M = 6.0


def sample_intrinsics(rng: np.random.Generator, height: int, width: int, jitter: float = 0.03) -> np.ndarray:
    """Return a KITTI-like (3, 3) K: focal 0.58 W (± ``jitter`` relative), principal point near the centre.

    KITTI's principal point lies a little above the image centre (c_y ≈ 0.46 H); we jitter around that.
    """
    f = 0.58 * width * (1.0 + rng.uniform(-jitter, jitter))
    cx = width * (0.5 + rng.uniform(-0.01, 0.01))
    cy = height * (0.47 + rng.uniform(-0.02, 0.02))
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def pose_from_angles(pos: np.ndarray, yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Return T_world_cam for a camera at ``pos`` heading ``yaw`` (from +x, CCW), ``pitch`` up, ``roll`` (rad).

    Zero pitch and roll give a level camera looking along (cos yaw, sin yaw, 0) with image-down = world -z.
    """
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    R = np.stack([right, down, fwd], 1)
    cp, sp = np.cos(pitch), np.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])  # positive pitch tilts the view up
    cr, sr = np.cos(roll), np.sin(roll)
    Rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = R @ Rx @ Rz
    T[:3, 3] = pos
    return T


@dataclass
class Trajectory:
    """A smooth camera path: ``kind`` is ``"car"`` or ``"drone"``; ``params`` define the motion.

    The pose at time ``t`` (s) is ``pose_from_angles(p(t), yaw(t), pitch(t), roll(t))`` with each term a
    constant-acceleration line plus a few sinusoids.
    """

    kind: str
    params: dict

    def _terms(self, t: float) -> tuple[np.ndarray, float, float, float]:
        q = self.params
        start, head = np.array(q["start"]), np.array(q["heading"])
        lateral = np.array([-head[1], head[0], 0.0])
        s = q["speed"] * t + 0.5 * q["accel"] * t * t
        wobble = sum(a * np.sin(w * t + ph) for a, w, ph in q["lateral"])
        ds = q["speed"] + q["accel"] * t
        dwobble = sum(a * w * np.cos(w * t + ph) for a, w, ph in q["lateral"])
        climb = sum(a * np.sin(w * t + ph) for a, w, ph in q["vertical"])
        pos = start + s * head + wobble * lateral + np.array([0.0, 0.0, climb])
        yaw = float(np.arctan2(head[1], head[0]) + np.arctan2(dwobble, max(ds, 0.5)))
        yaw += sum(a * np.sin(w * t + ph) for a, w, ph in q["yaw"])
        pitch = q["pitch0"] + sum(a * np.sin(w * t + ph) for a, w, ph in q["pitch"])
        roll = q["roll0"] + sum(a * np.sin(w * t + ph) for a, w, ph in q["roll"])
        return pos, yaw, float(pitch), float(roll)

    def pose(self, t: float) -> np.ndarray:
        """Return T_world_cam (4, 4) float64 at time ``t`` seconds."""
        pos, yaw, pitch, roll = self._terms(t)
        return pose_from_angles(pos, yaw, pitch, roll)

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Return the (N, 3) camera positions at ``times``."""
        return np.stack([self._terms(float(t))[0] for t in times])


def _sines(rng: np.random.Generator, n: int, amp: float, freq: tuple[float, float]) -> list[list[float]]:
    return [[float(rng.uniform(0.3, 1.0) * amp), float(rng.uniform(*freq) * 2 * np.pi), float(rng.uniform(0, 6.3))]
            for _ in range(n)]


def _car_params(rng: np.random.Generator, start: np.ndarray, heading: np.ndarray, speed: float,
                accel: float | None = None) -> dict:
    """Return a car trajectory's parameters: the path's line plus its small weaving, bouncing and tilting."""
    return {
        "start": start.tolist(), "heading": heading.tolist(), "speed": speed,
        "accel": float(np.clip(rng.normal(0.0, 1.0), -2.0, 2.0)) if accel is None else float(accel),
        "lateral": _sines(rng, 1, 0.4, (0.05, 0.2)), "vertical": _sines(rng, 1, 0.03, (0.8, 2.0)),
        "yaw": _sines(rng, 1, np.deg2rad(1.0), (0.2, 0.8)),
        "pitch0": float(rng.normal(0, np.deg2rad(1.0))), "pitch": _sines(rng, 1, np.deg2rad(0.7), (0.5, 1.5)),
        "roll0": float(rng.normal(0, np.deg2rad(0.5))), "roll": _sines(rng, 1, np.deg2rad(0.7), (0.3, 1.2)),
    }


def _lane_offset(rng: np.random.Generator, lanes: int, lane_width_m: float, along_y: bool, sign: float) -> float:
    """Return the across-road offset of a random lane for a car heading ``sign`` (right-hand traffic)."""
    return lane_centre_offset(int(rng.integers(0, lanes)), lane_width_m, along_y, sign)


def _road_point(centre: float, across: float, along: float, along_y: bool) -> np.ndarray:
    return np.array([centre + across, along, CAR_HEIGHT_M]) if along_y else \
        np.array([along, centre + across, CAR_HEIGHT_M])


def _car(rng: np.random.Generator, world: World, duration_s: float) -> Trajectory:
    if world.closures and world.config.approach_fraction > 0 and rng.random() < world.config.approach_fraction:
        return _approach(rng, world, duration_s)
    roads = world.roads
    along_y = rng.random() < 0.5
    centres, lanes = (roads.x_m, roads.x_lanes) if along_y else (roads.y_m, roads.y_lanes)
    inner = np.abs(centres) < world.config.size_m * 0.3
    i = int(rng.choice(np.flatnonzero(inner))) if inner.any() else int(np.argmin(np.abs(centres)))
    sign = 1.0 if rng.random() < 0.5 else -1.0
    across = _lane_offset(rng, lanes[i], roads.lane_width_m, along_y, sign)
    along = rng.uniform(-world.config.size_m * 0.25, world.config.size_m * 0.25)
    heading = np.array([0.0, sign, 0.0]) if along_y else np.array([sign, 0.0, 0.0])
    speed = rng.uniform(5.0, 20.0)
    return Trajectory("car", _car_params(rng, _road_point(centres[i], across, along, along_y), heading, speed))


def _approach(rng: np.random.Generator, world: World, duration_s: float) -> Trajectory:
    """Return a car slowing down towards a closed street's façade and ending 4-30 m short of it."""
    roads = world.roads
    closure = world.closures[int(rng.integers(len(world.closures)))]
    along_y = closure.along_y
    centres, lanes = (roads.x_m, roads.x_lanes) if along_y else (roads.y_m, roads.y_lanes)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    across = _lane_offset(rng, lanes[closure.road], roads.lane_width_m, along_y, sign)
    speed = rng.uniform(3.0, 12.0)
    # Braking at most to a crawl: the speed stays above 0.5 m/s over the sequence.
    accel = rng.uniform(-min(2.0, (speed - 0.5) / duration_s), 0.5)
    travel = speed * duration_s + 0.5 * accel * duration_s ** 2
    face = closure.lo if sign > 0 else closure.hi
    along = face - sign * (travel + rng.uniform(4.0, 30.0))
    heading = np.array([0.0, sign, 0.0]) if along_y else np.array([sign, 0.0, 0.0])
    return Trajectory("car", _car_params(rng, _road_point(centres[closure.road], across, along, along_y), heading,
                                         speed, accel))


def _drone(rng: np.random.Generator, world: World, duration_s: float) -> Trajectory:
    spots = blocks(world.roads)
    x0, x1, y0, y1 = spots[int(rng.integers(len(spots)))] if spots and rng.random() < 0.6 else (-60, 60, -60, 60)
    start = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(1.5, 14.0)])
    yaw = rng.uniform(0, 2 * np.pi)
    params = {
        "start": start.tolist(), "heading": [float(np.cos(yaw)), float(np.sin(yaw)), 0.0],
        "speed": float(rng.uniform(2.0, 10.0)), "accel": float(rng.normal(0.0, 1.0)),
        "lateral": _sines(rng, 2, 2.0, (0.05, 0.3)), "vertical": _sines(rng, 2, 1.5, (0.05, 0.3)),
        "yaw": _sines(rng, 2, np.deg2rad(15.0), (0.05, 0.3)),
        "pitch0": float(rng.uniform(-np.deg2rad(25), np.deg2rad(10))),
        "pitch": _sines(rng, 2, np.deg2rad(12.0), (0.1, 0.5)),
        "roll0": float(rng.normal(0, np.deg2rad(10.0))), "roll": _sines(rng, 2, np.deg2rad(20.0), (0.1, 0.5)),
    }
    return Trajectory("drone", params)


def collides(world: World, traj: Trajectory, duration_s: float, margin_m: float, clear_ahead_m: float = 0.0) -> bool:
    """Return True where the camera comes within ``margin_m`` of an object or the ground during the path, or of
    an object on the straight line ``clear_ahead_m`` beyond its end (the bonnet and the gap to a car ahead)."""
    times = np.linspace(0.0, duration_s, max(2, int(duration_s * 20) + 1))
    pos = traj.positions(times)
    if (pos[:, 2] < 0.5).any():
        return True
    if clear_ahead_m > 0:
        step = pos[-1] - pos[-2]
        step = step / max(float(np.linalg.norm(step)), 1e-9)
        pos = np.concatenate([pos, pos[-1] + step * np.arange(1.0, clear_ahead_m + 0.5)[:, None]])
    pts = torch.as_tensor(pos, dtype=torch.float32)
    return bool(world.prims.contains(pts, margin_m).any())


def sample_trajectory(rng: np.random.Generator, world: World, duration_s: float, drone: bool,
                      tries: int = 50) -> Trajectory:
    """Return a collision-free car or drone trajectory lasting ``duration_s`` seconds.

    A drone that finds no free path in ``tries`` draws flies above the roofs instead.
    """
    make, margin = (_drone, 1.0) if drone else (_car, 0.4)
    # A city with cars in its lanes keeps a car path's end that far behind the car ahead (none without them, so
    # that the paths of older cities are the same).
    ahead = CLEAR_AHEAD_M if not drone and world.config.lane_car_density > 0 else 0.0
    for _ in range(tries):
        traj = make(rng, world, duration_s)
        if not collides(world, traj, duration_s, margin, ahead):
            return traj
    traj = make(rng, world, duration_s)
    top = float((world.prims.center[:, 2] + world.prims.half[:, 2]).max()) if len(world.prims) else 10.0
    traj.params["start"][2] = top + 15.0
    return traj
