"""The virtual-city data source: what ``instantiate(cfg.data)`` returns for ``data=virtual_city``.

``prepare()`` renders every missing sequence into ``<root>/<config key>/`` with a progress bar and writes
``complete.json`` last. It is idempotent and resumable: complete sequences (manifest present, every file
at its recorded size and SHA-256) are kept; unfinished or damaged ones are rendered again, a warning naming
each damaged one. Everything is written under the folder's lock (``<folder>/.lock``), by this process or by
render workers that die with it (:mod:`fcndepth.virtual_city.workers`). ``dataset(split)`` prepares
automatically when ``auto_prepare`` is true (the default), else raises DataError telling the user to run
``python -m fcndepth task=prepare data=virtual_city``.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from fcndepth.errors import ConfigError, DataError
from fcndepth.io.atomic import file_lock, read_json, write_json_atomic
from fcndepth.speed.threads import torch_threads
from fcndepth.virtual_city.config import GeneratorConfig
from fcndepth.virtual_city.contact_sheet import write_contact_sheet
from fcndepth.virtual_city.dataset import FITS, VirtualCityDataset
from fcndepth.virtual_city.sequence import plan_sequence, render_frames
from fcndepth.virtual_city.workers import check_lock, init_worker
from fcndepth.virtual_city.writer import COMPLETE, CONFIG, check_sequence, sequence_dir, write_sequence

log = logging.getLogger(__name__)

PROVIDES = frozenset({"flow_gt", "flow_valid", "T_prev_from_t", "class_id", "instance_id", "road_tilt"})


def render_one(cfg_dict: dict, split: str, index: int, folder: str, device: str) -> int:
    """Render and write one sequence (in this process or a worker); return its frame count.

    In a render worker every write waits on :func:`~fcndepth.virtual_city.workers.check_lock`, so a worker
    never writes once its parent (the holder of the dataset lock) is gone.
    """
    cfg = GeneratorConfig(**cfg_dict)
    with torch_threads(1):
        plan = plan_sequence(cfg, split, index)
        seq = sequence_dir(Path(folder), split, index)
        write_sequence(seq, render_frames(cfg, plan, device), plan.K, plan.metadata(cfg), cfg.max_depth_m,
                       guard=check_lock)
    return plan.num_frames


def _plain(value):
    return OmegaConf.to_container(value, resolve=True) if isinstance(value, DictConfig) else value


class VirtualCitySource:
    """The built-in procedural dataset (see ``docs/virtual_city.md``).

    Args:
        root: parent folder of generated sets; each set lives in ``root/<config key>``.
        height, width: resolution of the items (multiples of 16 for the FCNs).
        render_height, render_width: rendered resolution; None = the item resolution.
        sequences: sequences per split, e.g. ``{"train": 14, "val": 2, "test": 4}``.
        frames_per_sequence: items per sequence (one lead-in frame more is rendered).
        seed: master seed (splits come from disjoint seeds).
        drone_fraction: share of drone sequences.
        max_depth_m: far limit of the depth ground truth.
        render_distance_m: objects beyond this are not drawn.
        fps: frame rate.
        shadows: cast shadows.
        shadow_texel_m: shadow-map texel size.
        ambient_occlusion: darken the ground's ambient light under and beside the objects standing on it.
        canopy_shadow_fraction: share of sequences whose ground is dappled by the shadows of foliage out of view.
        world: city generator options (``fcndepth.virtual_city.world.WorldConfig``).
        effects: image effects (``fcndepth.virtual_city.effects.EffectsConfig``).
        residential_fraction: share of sequences whose city is a residential district (``residential``).
        residential: city generator options of those sequences, over ``world``'s.
        fit: how items reach another resolution: ``resize`` or ``crop`` (centre crop to the aspect, then resize).
        auto_prepare: ``dataset()`` renders a missing set instead of raising.
        workers: processes rendering sequences in parallel (1 = in this process).
        device: torch device of the renderer (``cpu`` keeps files byte-identical across machines).
    """

    def __init__(self, root: str, height: int = 128, width: int = 416, render_height: int | None = None,
                 render_width: int | None = None, sequences: dict | None = None, frames_per_sequence: int = 20,
                 seed: int = 0, drone_fraction: float = 0.3, max_depth_m: float = 200.0,
                 render_distance_m: float = 300.0, fps: float = 10.0, shadows: bool = True,
                 shadow_texel_m: float = 0.4, ambient_occlusion: bool = False,
                 canopy_shadow_fraction: float = 0.0, world: dict | None = None,
                 effects: dict | None = None, residential_fraction: float = 0.0, residential: dict | None = None,
                 fit: str = "resize", auto_prepare: bool = True, workers: int = 1, device: str = "cpu") -> None:
        if fit not in FITS:
            raise ConfigError(f"data.fit: expected one of {FITS}, got {fit!r}")
        if int(workers) < 1:
            raise ConfigError(f"data.workers: expected an integer >= 1, got {workers!r}")
        if int(height) < 16 or int(width) < 16 or int(height) % 16 or int(width) % 16:
            raise ConfigError(f"data.height, data.width: items must be positive multiples of 16 (the FCNs "
                              f"downsample 16 times), got {height!r} x {width!r}; render_height/render_width "
                              "may be any size >= 8")
        self.root = Path(str(root))
        self.height, self.width = int(height), int(width)
        self.generator = GeneratorConfig(
            height=int(render_height or height), width=int(render_width or width),
            sequences=dict(_plain(sequences) or {"train": 14, "val": 2, "test": 4}),
            frames_per_sequence=int(frames_per_sequence), seed=int(seed), drone_fraction=float(drone_fraction),
            max_depth_m=float(max_depth_m), render_distance_m=float(render_distance_m), fps=float(fps),
            shadows=bool(shadows), shadow_texel_m=float(shadow_texel_m), ambient_occlusion=bool(ambient_occlusion),
            canopy_shadow_fraction=float(canopy_shadow_fraction),
            world=dict(_plain(world) or {}), effects=dict(_plain(effects) or {}),
            residential_fraction=float(residential_fraction), residential=dict(_plain(residential) or {}),
        )
        self.fit, self.auto_prepare = fit, bool(auto_prepare)
        self.workers, self.device = int(workers), str(device)
        # True once this object has seen the whole set match its checksums; later calls (dataset("val") after
        # dataset("train")) then check sizes only, instead of reading every file again.
        self._verified = False

    @property
    def splits(self) -> tuple[str, ...]:
        """Return the split names, in config order."""
        return tuple(self.generator.sequences)

    @property
    def provides(self) -> frozenset[str]:
        """Return the optional batch keys every item holds."""
        return PROVIDES

    @property
    def max_depth_m(self) -> float:
        """Return the far limit of the depth ground truth."""
        return self.generator.max_depth_m

    @property
    def folder(self) -> Path:
        """Return the folder this config's set lives in (``root/<config key>``)."""
        return self.root / self.generator.key()

    def describe(self) -> str:
        """Return one line for table captions."""
        g = self.generator
        counts = ", ".join(f"{k} {v}×{g.frames_per_sequence}" for k, v in g.sequences.items())
        return (f"virtual city {g.key()} (seed {g.seed}; {counts} frames; rendered {g.height}×{g.width}, items "
                f"{self.height}×{self.width}; depth ≤ {g.max_depth_m:g} m)")

    def _jobs(self) -> list[tuple[str, int]]:
        return [(s, i) for s, n in self.generator.sequences.items() for i in range(n)]

    def _survey(self, checksums: bool) -> tuple[list[tuple[str, int, str]], int]:
        """Return the unusable sequences as (split, index, why) and how many manifests lack checksums."""
        damaged, unchecked = [], 0
        for split, i in self._jobs():
            found = check_sequence(sequence_dir(self.folder, split, i), self.generator.frames_per_sequence + 1,
                                   checksums)
            if found.problem:
                damaged.append((split, i, found.problem))
            elif not found.has_checksums:
                unchecked += 1
        return damaged, unchecked

    def problems(self, checksums: bool = True) -> list[str]:
        """Return why each unfinished or damaged sequence is not usable (empty when the set is complete).

        Args:
            checksums: compare file contents with the manifests' checksums too, not only sizes.
        """
        return [why for _, _, why in self._survey(checksums)[0]]

    def is_complete(self, checksums: bool = True) -> bool:
        """Return True when ``complete.json`` exists and every sequence is intact (see :meth:`problems`)."""
        return (self.folder / COMPLETE).is_file() and not self.problems(checksums)

    def _warn_unchecked(self, unchecked: int) -> None:
        if unchecked:
            log.warning("%d of %d sequences in %s have manifests without checksums (written before fcndepth "
                        "recorded them): only their file sizes are checked; delete the folder and prepare again to "
                        "render them with checksums", unchecked, len(self._jobs()), self.folder)

    def _ready(self) -> bool:
        """Return True when the set is complete: by checksums the first time, by sizes once that has passed."""
        if not (self.folder / COMPLETE).is_file():
            return False
        damaged, unchecked = self._survey(checksums=not self._verified)
        if damaged:
            return False
        if not self._verified:
            self._warn_unchecked(unchecked)
            self._verified = True
        return True

    def _make_folder(self) -> Path:
        folder = self.folder
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise DataError(f"cannot create the dataset folder {folder} (data.root={self.root}): {exc}") from exc
        return folder

    def _check_config(self, folder: Path) -> None:
        """Write ``config.json`` or check that it holds this config (called under the lock)."""
        config_path = folder / CONFIG
        cfg = json.loads(json.dumps(self.generator.to_dict()))  # tuples as JSON lists, to compare with the file
        if config_path.is_file():
            if read_json(config_path) != cfg:
                raise DataError(f"{config_path} holds another generator config than the one named by the folder "
                                f"({self.generator.key()}); delete {folder} and prepare again")
        else:
            write_json_atomic(config_path, cfg)

    def prepare(self) -> Path:
        """Render whatever is missing or damaged and return the dataset folder.

        A complete set costs one read of its files (checksums, about 0.5 s per 1,000 frames of 128x416 from
        the page cache) the first time this object checks it, and a size check after that.

        Raises:
            DataError: if the folder cannot be written, or holds a different config.
        """
        if self._ready():
            return self.folder
        folder = self._make_folder()
        with file_lock(folder / ".lock"):
            self._check_config(folder)
            damaged, unchecked = self._survey(checksums=True)
            # Another job may have finished the set while we waited for the lock.
            if damaged or not (folder / COMPLETE).is_file():
                self._prepare_locked(folder, damaged)
            self._warn_unchecked(unchecked)
            self._verified = True
        return folder

    def _prepare_locked(self, folder: Path, damaged: list[tuple[str, int, str]]) -> None:
        (folder / COMPLETE).unlink(missing_ok=True)
        for split, i, problem in damaged:
            if "no manifest" not in problem and "not finished" not in problem:
                log.warning("re-rendering damaged sequence %s/%04d: %s", split, i, problem)
        if damaged:
            self._render(folder, [(split, i) for split, i, _ in damaged])
        write_contact_sheet(self, folder / "contact_sheet.png")
        write_json_atomic(folder / COMPLETE, {
            "config_key": self.generator.key(), "sequences": self.generator.sequences,
            "frames_per_sequence": self.generator.frames_per_sequence,
        })
        log.info("virtual city ready in %s", folder)

    def _render(self, folder: Path, todo: list[tuple[str, int]]) -> None:
        n_frames = self.generator.frames_per_sequence + 1
        cfg = self.generator.to_dict()
        cfg.pop("renderer_version")
        bar = tqdm(total=len(todo) * n_frames, desc=f"virtual city {self.generator.key()}", unit="frame")
        with bar:
            if self.workers == 1 or len(todo) == 1:
                for split, i in todo:
                    render_one(cfg, split, i, str(folder), self.device)
                    bar.update(n_frames)
                return
            ctx = multiprocessing.get_context("spawn")
            # Workers die with this process and write only while it holds the lock (fcndepth.virtual_city.workers).
            with ProcessPoolExecutor(min(self.workers, len(todo)), mp_context=ctx, initializer=init_worker,
                                     initargs=(os.getpid(), str(folder / ".lock"))) as pool:
                futures = [pool.submit(render_one, cfg, s, i, str(folder), self.device) for s, i in todo]
                try:
                    for fut in futures:
                        bar.update(fut.result())
                except BaseException:
                    # Drop the queued sequences; the running ones end before the lock is released.
                    pool.shutdown(cancel_futures=True)
                    raise

    def dataset(self, split: str) -> VirtualCityDataset:
        """Return the Dataset of ``split`` (preparing the set first when ``auto_prepare``).

        Raises:
            ConfigError: on an unknown split.
            DataError: if the set is incomplete and ``auto_prepare`` is false.
        """
        if split not in self.splits:
            raise ConfigError(f"split {split!r} unknown; this source has {list(self.splits)}")
        if self.auto_prepare:
            self.prepare()
        elif not self._ready():
            problems = self.problems(checksums=not self._verified) or [f"{self.folder / COMPLETE} missing"]
            raise DataError(f"virtual city set {self.folder} is not complete ({problems[0]}); run "
                            "`python -m fcndepth task=prepare data=virtual_city` (with your overrides) first")
        g = self.generator
        return VirtualCityDataset(self.folder, split, g.sequences[split], g.frames_per_sequence, self.height,
                                  self.width, g.max_depth_m, self.fit)
