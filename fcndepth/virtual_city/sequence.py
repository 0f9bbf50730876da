"""One sequence of the dataset: a city, a lighting, a trajectory, intrinsics, effects, and its frames.

:func:`plan_sequence` draws everything random from the sequence's seed; :func:`render_frames` yields the
frames with their ground truth. Frame 0 is a lead-in: it has no previous frame and so no flow.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch

from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.effects import SequenceEffects, apply_camera, apply_haze, sample_effects
from fcndepth.virtual_city.flow import flow_from_depth
from fcndepth.virtual_city.render import CanopyShadows, Renderer
from fcndepth.virtual_city.shading import Lighting, sample_lighting
from fcndepth.virtual_city.trajectory import Trajectory, sample_intrinsics, sample_trajectory
from fcndepth.virtual_city.world import World, generate_world

SHADOW_MARGIN_M = 120.0
# The texel of the ambient-occlusion map: fine enough for the dark strip under a parked car (0.2-0.3 m high).
AMBIENT_TEXEL_M = 0.2
# The ambient-occlusion map covers the trajectory plus this margin (a car's dark strip beyond it is under a pixel).
AMBIENT_MARGIN_M = 80.0


@dataclass
class SequencePlan:
    """Everything random about one sequence, drawn from its seed."""

    split: str
    index: int
    world: World
    lighting: Lighting
    trajectory: Trajectory
    K: np.ndarray
    effects: SequenceEffects
    num_frames: int
    fps: float
    residential: bool = False
    canopy: CanopyShadows | None = None

    def poses(self) -> np.ndarray:
        """Return the (N, 4, 4) T_world_cam of the sequence's frames."""
        return np.stack([self.trajectory.pose(i / self.fps) for i in range(self.num_frames)])

    def metadata(self, cfg: GeneratorConfig) -> dict:
        """Return the JSON metadata of the sequence: config, seeds, trajectory, lighting, effects (and whether its
        city is residential, and its canopy shadows, in sets that have them)."""
        district = {"residential": self.residential} if cfg.residential_fraction else {}
        if cfg.canopy_shadow_fraction:
            district["canopy"] = self.canopy.to_dict() if self.canopy is not None else None
        return {**district,
            "generator": cfg.to_dict(), "config_key": cfg.key(), "split": self.split, "index": self.index,
            "seed_entropy": [int(cfg.seed), self.split, self.index], "world_seed": self.world.seed,
            "num_objects": len(self.world.prims),
            "trajectory": {"kind": self.trajectory.kind, **self.trajectory.params},
            "lighting": self.lighting.to_dict(), "effects": self.effects.to_dict(), "K": self.K.tolist(),
            "height": cfg.height, "width": cfg.width, "fps": self.fps, "num_frames": self.num_frames,
            "max_depth_m": cfg.max_depth_m,
        }


def plan_sequence(cfg: GeneratorConfig, split: str, index: int) -> SequencePlan:
    """Return the plan of sequence ``index`` of ``split`` (the same config always gives the same plan)."""
    rng = np.random.default_rng(cfg.sequence_seed(split, index))
    residential = cfg.is_residential(split, index)
    world = generate_world(int(rng.integers(0, 2**31 - 1)), cfg.residential_world() if residential else cfg.world)
    lighting = sample_lighting(rng, world.seed)
    num_frames = cfg.frames_per_sequence + 1
    drone = bool(rng.random() < cfg.drone_fraction)
    traj = sample_trajectory(rng, world, num_frames / cfg.fps, drone)
    K = sample_intrinsics(rng, cfg.height, cfg.width)
    effects = sample_effects(rng, cfg.effects)
    return SequencePlan(split, index, world, lighting, traj, K, effects, num_frames, cfg.fps, residential,
                        cfg.canopy(split, index))


def make_renderer(cfg: GeneratorConfig, plan: SequencePlan, device: str | torch.device = "cpu") -> Renderer:
    """Return the renderer of a sequence, with its shadow map covering the trajectory plus a margin (and its canopy
    shadows, if it has them)."""
    renderer = Renderer(plan.world, plan.lighting, cfg.height, cfg.width, cfg.render_distance_m, device)
    pos = plan.trajectory.positions(np.arange(plan.num_frames) / plan.fps)

    def region(margin: float) -> tuple[float, float, float, float]:
        return (pos[:, 0].min() - margin, pos[:, 0].max() + margin, pos[:, 1].min() - margin, pos[:, 1].max() + margin)

    if cfg.shadows:
        renderer.build_shadows(region(SHADOW_MARGIN_M), cfg.shadow_texel_m)
    if cfg.ambient_occlusion:
        renderer.build_ambient_occlusion(region(AMBIENT_MARGIN_M), AMBIENT_TEXEL_M)
    renderer.canopy = plan.canopy
    return renderer


def render_frames(cfg: GeneratorConfig, plan: SequencePlan, device: str | torch.device = "cpu") -> Iterator[dict]:
    """Yield the sequence's frames in order, each a dict of numpy arrays.

    Keys: ``rgb`` (H, W, 3) float32 in [0, 1] with effects; ``depth`` (H, W) camera z (inf on sky);
    ``range_m``; ``class_id`` (H, W) uint8; ``instance_id`` (H, W) int64 (0 = ground or sky); ``pose`` (4, 4)
    T_world_cam; ``flow`` (H, W, 2) and ``flow_valid`` (H, W) (None for frame 0); ``effects`` (per-frame
    values, for the metadata).
    """
    renderer = make_renderer(cfg, plan, device)
    K = torch.as_tensor(plan.K, dtype=torch.float32)
    fx = plan.effects
    horizon = torch.tensor(plan.lighting.sky_horizon, dtype=torch.float32, device=renderer.device)
    gen = torch.Generator().manual_seed(int(np.random.default_rng(cfg.sequence_seed(plan.split, plan.index))
                                            .integers(0, 2**62)))
    drift = np.random.default_rng(plan.world.seed).normal(0.0, cfg.effects.exposure_drift_std, plan.num_frames)
    prev_pose, prev_depth = None, None
    for i in range(plan.num_frames):
        pose = plan.trajectory.pose(i / plan.fps)
        T = torch.as_tensor(pose, dtype=torch.float32)
        frame = renderer.render(K, T)
        rgb = frame.rgb
        if fx.motion_blur_exposure:
            # Average sub-frames over the exposure, which ends at the frame's own time.
            n = fx.motion_blur_subframes
            acc = rgb.clone()
            for k in range(1, n):
                t_sub = (i - fx.motion_blur_exposure * k / (n - 1)) / plan.fps
                acc += renderer.render(K, torch.as_tensor(plan.trajectory.pose(t_sub), dtype=torch.float32)).rgb
            rgb = acc / n
        if fx.haze_visibility_m:
            rgb = apply_haze(rgb, frame.range_m, horizon, fx.haze_visibility_m)
        log2_gain = fx.log2_gain + float(np.cumsum(drift)[i])
        rgb = apply_camera(rgb, log2_gain, fx.white_balance, fx.noise_std, gen)
        flow = flow_valid = None
        if prev_pose is not None:
            T_prev_from_t = torch.as_tensor(np.linalg.inv(prev_pose) @ pose)
            flow, flow_valid = flow_from_depth(frame.depth, K, T_prev_from_t, prev_depth)
            flow, flow_valid = flow.cpu().numpy(), flow_valid.cpu().numpy()
        yield {
            "rgb": rgb.cpu().numpy(), "depth": frame.depth.cpu().numpy(), "range_m": frame.range_m.cpu().numpy(),
            "class_id": frame.class_id.cpu().numpy().astype(np.uint8), "instance_id": frame.instance_id.cpu().numpy(),
            "pose": pose,
            "flow": flow, "flow_valid": flow_valid, "effects": {"log2_gain": log2_gain},
        }
        prev_pose, prev_depth = pose, frame.depth
