"""The generator config: everything that changes the rendered files, and the hash that names the folder."""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import asdict, dataclass, field

import numpy as np

from fcndepth.errors import ConfigError
from fcndepth.virtual_city.effects import EffectsConfig
from fcndepth.virtual_city.neutral import NEUTRAL_GENERATOR, NEUTRAL_WORLD, RESIDENTIAL_KEYS
from fcndepth.virtual_city.render import CanopyShadows, check_resolution
from fcndepth.virtual_city.world import WorldConfig

# Bump when the renderer's output changes for the same config, so stale folders are never reused
# (3: instance/*.png, the object instance ids, written beside the class ids).
RENDERER_VERSION = 3


@dataclass
class GeneratorConfig:
    """What the generated set holds; its :meth:`key` names the dataset folder.

    Args:
        height, width: rendered resolution in pixels.
        sequences: number of sequences per split, e.g. ``{"train": 14, "val": 2, "test": 4}``.
        frames_per_sequence: frames per sequence that have a previous frame (one more is rendered first).
        seed: the master seed; each sequence's city comes from (seed, split, index), so splits never share one.
        drone_fraction: share of sequences flown by a drone instead of driven by a car.
        max_depth_m: far limit of the depth ground truth (at most 255 m, the KITTI PNG range).
        render_distance_m: objects beyond this are not drawn.
        fps: frame rate of the sequences.
        shadows: cast shadows via a shadow map.
        shadow_texel_m: size of a shadow-map texel on the ground.
        ambient_occlusion: darken the ground's ambient light where objects standing on it hide the sky (under
            parked cars, along walls; :class:`~fcndepth.virtual_city.render.AmbientOcclusionMap`).
        canopy_shadow_fraction: share of sequences (drawn per sequence, from its own seed stream) whose ground is
            dappled by the shadows of foliage out of view (:class:`~fcndepth.virtual_city.render.CanopyShadows`;
            :meth:`canopy` draws its coverage and sizes).
        world: the city generator's parameters (:class:`WorldConfig`).
        effects: image effects (:class:`EffectsConfig`).
        residential_fraction: share of sequences (drawn per sequence) whose city is a residential district: built
            with :meth:`residential_world`, ``world`` with the ``residential`` options on top.
        residential: :class:`WorldConfig` options that make a city residential (e.g. low houses, one lane each way,
            narrow sidewalks, small blocks); the others are ``world``'s.
    """

    height: int = 128
    width: int = 416
    sequences: dict[str, int] = field(default_factory=lambda: {"train": 14, "val": 2, "test": 4})
    frames_per_sequence: int = 20
    seed: int = 0
    drone_fraction: float = 0.3
    max_depth_m: float = 200.0
    render_distance_m: float = 300.0
    fps: float = 10.0
    shadows: bool = True
    shadow_texel_m: float = 0.4
    ambient_occlusion: bool = False
    canopy_shadow_fraction: float = 0.0
    world: WorldConfig = field(default_factory=WorldConfig)
    effects: EffectsConfig = field(default_factory=EffectsConfig)
    residential_fraction: float = 0.0
    residential: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.world, dict):
            self.world = make_dataclass_from(WorldConfig, self.world, "world")
        self.residential = dict(self.residential or {})
        self.residential_world()  # ConfigError now, naming residential, on an unknown or bad option
        if isinstance(self.effects, dict):
            self.effects = make_dataclass_from(EffectsConfig, self.effects, "effects")
        check_resolution(self.height, self.width)
        self.sequences = {str(k): int(v) for k, v in dict(self.sequences).items()}
        if not self.sequences:
            raise ConfigError("sequences: expected at least one split (e.g. {train: 14, val: 2, test: 4}), got none")
        empty = [k for k, v in self.sequences.items() if v < 1]
        if empty:
            # Name the offending splits: "at least one split" read as satisfied when the others were >= 1.
            raise ConfigError(f"sequences.{empty[0]}: every split needs at least 1 sequence, got "
                              f"{', '.join(f'{k}={self.sequences[k]}' for k in empty)} (sequences: {self.sequences}); "
                              f"leave a split out with ~data.sequences.{empty[0]} instead of setting it to 0")
        checks = [
            ("frames_per_sequence", 1 <= self.frames_per_sequence <= 100000, "an integer >= 1"),
            ("drone_fraction", 0.0 <= self.drone_fraction <= 1.0, "within [0, 1]"),
            ("residential_fraction", 0.0 <= self.residential_fraction <= 1.0, "within [0, 1]"),
            ("canopy_shadow_fraction", 0.0 <= self.canopy_shadow_fraction <= 1.0, "within [0, 1]"),
            ("max_depth_m", 1.0 <= self.max_depth_m <= 255.0, "within [1, 255] (KITTI depth PNGs end at 256 m)"),
            ("render_distance_m", self.render_distance_m >= self.max_depth_m, "at least max_depth_m"),
            ("fps", 0.5 <= self.fps <= 1000.0, "within [0.5, 1000]"),
            ("shadow_texel_m", 0.05 <= self.shadow_texel_m <= 5.0, "within [0.05, 5]"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ConfigError(f"{name}: expected {expected}, got {getattr(self, name)!r}")

    def to_dict(self) -> dict:
        """Return the config as plain JSON-ready values (with the renderer version)."""
        out = asdict(self)
        out["world"] = {k: v for k, v in out["world"].items() if k not in NEUTRAL_WORLD or v != NEUTRAL_WORLD[k]}
        if not self.residential_fraction:
            for k in RESIDENTIAL_KEYS:
                del out[k]
        for k, neutral in NEUTRAL_GENERATOR.items():
            if out[k] == neutral:
                del out[k]
        out["renderer_version"] = RENDERER_VERSION
        return out

    def residential_world(self) -> WorldConfig:
        """Return the city generator's parameters of a residential sequence: ``world`` with ``residential`` on top.

        Raises:
            ConfigError: naming ``residential`` and the known options, on an unknown or invalid one.
        """
        known = set(WorldConfig.__dataclass_fields__)
        unknown = sorted(set(self.residential) - known)
        if unknown:
            raise ConfigError(f"residential: unknown option(s) {unknown}; known: {sorted(known)}")
        try:
            return WorldConfig(**{**asdict(self.world), **self.residential})
        except ConfigError as err:
            raise ConfigError(f"residential: {err}") from None

    def is_residential(self, split: str, index: int) -> bool:
        """Return whether sequence ``index`` of ``split`` is residential (its own seed stream: the other draws of
        a sequence are those of a set without residential sequences)."""
        if not self.residential_fraction:
            return False
        return bool(self._own_stream(split, index, "residential").random() < self.residential_fraction)

    def canopy(self, split: str, index: int) -> CanopyShadows | None:
        """Return the canopy shadows of sequence ``index`` of ``split``, or None where it has none (its own seed
        stream, as :meth:`is_residential`'s: the other draws of a sequence are those of a set without them).

        A canopy leaves 15-50 % of the ground in shadow, in crown patches of 4-12 m with gaps of 0.4-1.2 m
        between the leaves.
        """
        if not self.canopy_shadow_fraction:
            return None
        rng = self._own_stream(split, index, "canopy")
        if rng.random() >= self.canopy_shadow_fraction:
            return None
        return CanopyShadows(coverage=float(rng.uniform(0.15, 0.5)), leaf_m=float(rng.uniform(0.4, 1.2)),
                             patch_m=float(rng.uniform(4.0, 12.0)), seed=int(rng.integers(0, 2**16)))

    def key(self) -> str:
        """Return a 12-hex-digit hash of :meth:`to_dict`: the name of the dataset folder."""
        text = json.dumps(self.to_dict(), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def _own_stream(self, split: str, index: int, name: str) -> np.random.Generator:
        """Return a generator for the draws ``name`` of sequence ``index`` of ``split``, apart from the sequence's
        main stream (:meth:`sequence_seed`), so that an option drawing from it changes none of the other draws."""
        seq = np.random.SeedSequence([*self.sequence_seed(split, index).entropy, zlib.crc32(name.encode())])
        return np.random.default_rng(seq)

    def sequence_seed(self, split: str, index: int) -> np.random.SeedSequence:
        """Return the seed sequence of sequence ``index`` of ``split`` (disjoint across splits and indices)."""
        return np.random.SeedSequence([int(self.seed), zlib.crc32(split.encode()), int(index)])


def make_dataclass_from(cls, values: dict, where: str):
    """Return ``cls(**values)``, raising ConfigError naming ``where`` and the known fields on an unknown key."""
    known = set(cls.__dataclass_fields__)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown option(s) {unknown}; known: {sorted(known)}")
    return cls(**values)
