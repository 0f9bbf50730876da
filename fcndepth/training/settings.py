"""The trainer's settings (``conf/trainer/*.yaml``), validated when Hydra builds them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from fcndepth.errors import ConfigError
from fcndepth.training.ema import check_decay

OPTIMIZERS = ("sgd", "adam")
SCHEDULES = ("step", "cosine", "constant")
MONITOR_MODES = ("min", "max")


@dataclass
class TrainerSettings:
    """How to train: optimiser, learning-rate schedule, precision, validation and checkpointing.

    Args:
        epochs: passes over the training split.
        batch_size: frames per optimiser step and process (under DDP the global batch is ``world_size`` times it).
        optimizer: ``sgd`` (with ``momentum``; the paper's) or ``adam``.
        lr: the initial learning rate (the paper's 1e-3).
        momentum: SGD momentum (ignored by Adam).
        weight_decay: L2 penalty.
        lr_schedule: ``step`` (multiply by ``lr_gamma`` at each of ``lr_milestones``), ``cosine`` (to
            ``lr_min_factor`` × lr) or ``constant``.
        lr_milestones: fractions of the total step count at which the ``step`` schedule decays.
        lr_gamma: the ``step`` schedule's factor.
        lr_min_factor: the ``cosine`` schedule's final fraction of ``lr``.
        warmup_steps: linear warm-up from 0 over this many steps (0: none).
        grad_clip_norm: clip the gradients' global L2 norm to this (null: no clipping).
        precision: ``auto`` (bf16 autocast + channels_last where the device supports it, else fp32), ``bf16``, ``fp32``.
        num_workers: data-loader worker processes (0: load in the training process).
        val_every_epochs: validate after every N-th epoch (and always after the last one).
        monitor: the validation value choosing ``best.pt``: ``loss`` or a metric name (``delta1``, ``abs_rel``...).
        monitor_mode: ``min`` or ``max`` for ``monitor``.
        checkpoint_every_steps: also write ``last.pt`` every N optimiser steps (null: at epoch ends only), which
            bounds what a killed run loses.
        resume: null (start fresh), ``auto`` (``checkpoints/last.pt`` of this run's folder if present) or a path.
        overwrite: let a fresh run (``resume`` null, or ``auto`` with no ``last.pt`` yet) replace the
            ``checkpoints/last.pt`` and ``best.pt`` already in its folder; false refuses with a ConfigError.
        progress: show the tqdm bar.
        log_every_steps: record the training loss in the history every N steps.
        hflip_prob: share of training pairs mirrored left to right (frames, depth, K, exact flow and pose
            together; :func:`fcndepth.training.pairs.hflip_pairs`).
        static_pair_prob: share of training pairs whose previous frame is replaced by the current one, so
            that a flow model also learns depth without motion, as on a single frame
            (:func:`fcndepth.training.pairs.static_pairs`).
        recolour_prob: share of training pairs given another channel order, hue and saturation, the same for
            both frames (:func:`fcndepth.training.pairs.recolour_pairs`).
        zoom_prob: share of training pairs zoomed into a random window, K adjusted
            (:func:`fcndepth.training.pairs.zoom_pairs`).
        max_zoom: the largest zoom factor (uniform in [1, max_zoom]).
        image_drop_prob: share of the training pairs with motion whose image a flow network sees as a flat
            grey, so that it learns depth from the flow (:func:`fcndepth.training.pairs.blank_images`); drawn
            after the motionless pairs, which keep their image.
        tensorboard: also write the history as a TensorBoard log in ``<run>/tensorboard`` (optional extra).
        ema_decay: keep an exponential moving average of the weights with this decay (null: none); validation,
            ``best.pt`` and every checkpoint's ``model`` are then the average (:mod:`fcndepth.training.ema`), and
            the trained weights travel beside it as ``train_model`` for resuming.
        ground_weight: weight of the ground mask's binary cross-entropy against the renderer's classes, for a
            network with a vertical world (``model.vertical_world``; :func:`fcndepth.models.vertical.ground_loss`);
            other networks have no ground mask and ignore it.
        tilt_weight: weight of the road tilt's Huber loss against the camera's true roll and pitch (``road_tilt`` of
            the virtual city's items), for a network with ``model.vertical_tilt``
            (:func:`fcndepth.models.vertical.tilt_loss`); data without ``road_tilt`` leaves the tilt to the depth
            loss alone.

    Raises:
        ConfigError: naming the field for an out-of-range or unknown value.
    """

    epochs: int = 20
    batch_size: int = 8
    optimizer: str = "sgd"
    lr: float = 1e-3
    momentum: float = 0.9
    weight_decay: float = 0.0
    lr_schedule: str = "step"
    lr_milestones: tuple[float, ...] = (0.6, 0.85)
    lr_gamma: float = 0.1
    lr_min_factor: float = 0.01
    warmup_steps: int = 0
    grad_clip_norm: float | None = None
    precision: str = "auto"
    num_workers: int = 0
    val_every_epochs: int = 1
    monitor: str = "loss"
    monitor_mode: str = "min"
    checkpoint_every_steps: int | None = None
    resume: str | None = None
    overwrite: bool = False
    progress: bool = True
    log_every_steps: int = 1
    hflip_prob: float = 0.0
    static_pair_prob: float = 0.0
    recolour_prob: float = 0.0
    zoom_prob: float = 0.0
    max_zoom: float = 1.3
    image_drop_prob: float = 0.0
    tensorboard: bool = False
    ema_decay: float | None = None
    ground_weight: float = 1.0
    tilt_weight: float = 0.0

    def __post_init__(self) -> None:
        self.lr_milestones = tuple(float(m) for m in self.lr_milestones)
        for name in ("epochs", "batch_size", "val_every_epochs", "log_every_steps"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"trainer.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("num_workers", "warmup_steps"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"trainer.{name} must be >= 0, got {getattr(self, name)}")
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"trainer.optimizer: expected one of {list(OPTIMIZERS)}, got {self.optimizer!r}")
        if self.lr_schedule not in SCHEDULES:
            raise ConfigError(f"trainer.lr_schedule: expected one of {list(SCHEDULES)}, got {self.lr_schedule!r}")
        if self.monitor_mode not in MONITOR_MODES:
            raise ConfigError(f"trainer.monitor_mode: expected min or max, got {self.monitor_mode!r}")
        if self.precision not in ("auto", "bf16", "fp32"):
            raise ConfigError(f"trainer.precision: expected auto, bf16 or fp32, got {self.precision!r}")
        if not float(self.lr) > 0:
            raise ConfigError(f"trainer.lr must be > 0, got {self.lr}")
        if not 0 < float(self.lr_gamma) <= 1:
            raise ConfigError(f"trainer.lr_gamma must be in (0, 1], got {self.lr_gamma}")
        if not 0 <= float(self.lr_min_factor) <= 1:
            raise ConfigError(f"trainer.lr_min_factor must be in [0, 1], got {self.lr_min_factor}")
        if any(not 0 < m < 1 for m in self.lr_milestones) or list(self.lr_milestones) != sorted(self.lr_milestones):
            raise ConfigError(f"trainer.lr_milestones must be increasing fractions in (0, 1), got {self.lr_milestones}")
        for name in ("hflip_prob", "static_pair_prob", "recolour_prob", "zoom_prob", "image_drop_prob"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ConfigError(f"trainer.{name} must be in [0, 1], got {getattr(self, name)}")
        if not 1.0 <= float(self.max_zoom) <= 4.0:
            raise ConfigError(f"trainer.max_zoom must be in [1, 4], got {self.max_zoom}")
        if self.grad_clip_norm is not None and not float(self.grad_clip_norm) > 0:
            raise ConfigError(f"trainer.grad_clip_norm must be > 0 or null, got {self.grad_clip_norm}")
        if self.checkpoint_every_steps is not None and int(self.checkpoint_every_steps) < 1:
            raise ConfigError(f"trainer.checkpoint_every_steps must be >= 1 or null, got {self.checkpoint_every_steps}")
        self.ema_decay = check_decay(self.ema_decay)
        for name in ("ground_weight", "tilt_weight"):
            value = float(getattr(self, name))
            if not (value >= 0 and math.isfinite(value)):
                raise ConfigError(f"trainer.{name} must be a finite weight >= 0, got {getattr(self, name)}")
        if not isinstance(self.overwrite, bool):
            raise ConfigError(f"trainer.overwrite: expected true or false, got {self.overwrite!r}")

    def to_dict(self) -> dict[str, Any]:
        """Return the settings as a plain dict."""
        return asdict(self)
