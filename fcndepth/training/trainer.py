"""The training loop: augment both frames, compute flow, assemble the input, step, validate, checkpoint.

Resuming is exact on one process with a fixed seed: the sampler's order depends only on ``seed + epoch``
(and skips the batches already done), the schedule is per step, every RNG state is captured at the
start of each step, and the epoch's running sums travel in the checkpoint, so a run killed (or stopped with
Ctrl-C, SIGTERM or SIGUSR1) and resumed from its last checkpoint ends with the weights and the history an
uninterrupted run would have had.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset
from tqdm.auto import tqdm

from fcndepth.checkpoint import load_checkpoint, save_checkpoint
from fcndepth.device import autocast, choose_precision
from fcndepth.errors import CheckpointError, ConfigError, DataError
from fcndepth.evaluation import check_data_for_inputs, evaluate_model, make_loader, to_device
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.inference import FlowBackend, apply_precision, batch_intrinsics, model_input
from fcndepth.io.atomic import write_json_atomic
from fcndepth.models.fcn import MAX_TILT
from fcndepth.models.vertical import ground_loss, pop_ground_logit, pop_tilt, tilt_loss
from fcndepth.training.distributed import DistInfo, mean_over_processes
from fcndepth.training.ema import WeightAverage
from fcndepth.training.epoch_totals import EpochTotals
from fcndepth.training.optim import build_optimizer, build_scheduler
from fcndepth.training.pairs import blank_images, draw_mask, hflip_pairs, recolour_pairs, static_pairs, zoom_pairs
from fcndepth.training.resume import check_resumable, resolve_resume
from fcndepth.training.rng import capture_rng, restore_rng
from fcndepth.training.sampling import ResumableSampler
from fcndepth.training.settings import TrainerSettings
from fcndepth.training.signals import StopOnSignal, TrainingStopped
from fcndepth.training.tensorboard import TensorBoardLog

log = logging.getLogger(__name__)

LossFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass
class TrainResult:
    """What :meth:`Trainer.fit` returns."""

    history: dict[str, list[dict[str, Any]]]
    last_path: Path | None
    best_path: Path | None
    best_value: float | None
    epochs_done: int
    steps_done: int
    precision: str
    extra: dict[str, Any] = field(default_factory=dict)


class Trainer:
    """Trains a depth model on frame pairs with ground-truth depth.

    Args:
        model: the depth model (``inputs``, ``forward(x, K=None)``), on the CPU or ``device``.
        loss_fn: ``loss(pred, depth, valid) -> scalar`` (masked by ``valid`` and the loss's depth range).
        settings: the trainer settings.
        flow_backend: the flow backend (None for image models).
        flow_norm: the flow normalisation for the network input.
        device: where this process trains.
        out_dir: the run folder; checkpoints go to ``out_dir/checkpoints``, the curves to ``history.json``.
        meta: the checkpoint ``meta`` dict (inputs, flow_input, flow, height, width, depth range, hash, name).
        model_config: the model's ``_target_`` + arguments, so that :func:`fcndepth.checkpoint.load_model` can
            rebuild it.
        config: the resolved run config stored in checkpoints (None: not stored).
        augment: ``a(image_t, image_prev, depth=..., generator=...) -> (image_t, image_prev)`` or None.
        evaluator: a ``DepthEvaluator`` for validation metrics (None: validation loss only).
        seed: the run's seed (data order, augmentation).
        dist_info: this process's place in a DDP job.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        loss_fn: LossFn,
        settings: TrainerSettings,
        flow_backend: FlowBackend | None,
        flow_norm: FlowNormalization,
        device: torch.device,
        out_dir: str | os.PathLike,
        meta: Mapping[str, Any],
        model_config: Mapping[str, Any],
        config: Mapping[str, Any] | None = None,
        augment: Callable[..., tuple[torch.Tensor, torch.Tensor]] | None = None,
        evaluator: Any = None,
        seed: int = 0,
        dist_info: DistInfo | None = None,
    ) -> None:
        self.settings = settings
        self.dist = dist_info or DistInfo()
        self.device = torch.device(device)
        self.precision = choose_precision(settings.precision, self.device)
        # Validation runs bf16 without gradients: the same layout and ReLU as prepare_model gives inference.
        self.model = apply_precision(model.to(self.device), self.device, self.precision)
        self.inputs = model.inputs
        if settings.image_drop_prob > 0 and self.inputs == "image":
            raise ConfigError(f"trainer.image_drop_prob={settings.image_drop_prob}: the model reads the image alone "
                              "(inputs image), so blanking it leaves nothing to learn from; set it to 0")
        self.loss_fn = loss_fn
        self.flow_backend = flow_backend
        self.flow_norm = flow_norm
        self.augment = augment
        self.evaluator = evaluator
        self.seed = int(seed)
        self.out_dir = Path(out_dir)
        self.checkpoint_dir = self.out_dir / "checkpoints"
        self.meta = dict(meta)
        self.model_config = dict(model_config)
        self.config = dict(config) if config is not None else None
        self.aug_gen = torch.Generator(device=self.device).manual_seed(self.seed + 7919 * (self.dist.rank + 1))
        self.loader_gen = torch.Generator().manual_seed(self.seed)
        self.net: torch.nn.Module = self.model
        if self.dist.enabled:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = DistributedDataParallel(self.model, device_ids=ids)
        self.optimizer = build_optimizer(self.model.parameters(), settings)
        self.ema = WeightAverage(self.model, settings.ema_decay) if settings.ema_decay is not None else None
        self.scheduler: torch.optim.lr_scheduler.LambdaLR | None = None
        self.epoch = 0
        self.step = 0
        self.step_in_epoch = 0
        self.history: dict[str, list[dict[str, Any]]] = {"steps": [], "epochs": []}
        self.best: dict[str, Any] = {"value": None, "epoch": None}
        self.epoch_totals = EpochTotals()
        # The RNG states matching the step counters (taken after each step), saved when interrupted mid-step.
        self._rng_now: dict[str, Any] | None = None
        self.tb = TensorBoardLog(self.out_dir / "tensorboard", False)
        self._total_steps, self._session = 0, (time.perf_counter(), 0)

    # -- checkpoints -------------------------------------------------------------------------------
    def _state(self, rng: dict[str, Any]) -> dict[str, Any]:
        # "model" holds the weights inference uses (the average, with ema_decay); the trained ones resume training.
        extra = {} if self.ema is None else {"train_model": self.model.state_dict(), "ema_updates": self.ema.updates}
        return {
            "model": self.model.state_dict() if self.ema is None else self.ema.state_dict(),
            **extra,
            "model_config": self.model_config,
            "meta": self.meta,
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict() if self.scheduler is not None else None,
            "epoch": self.epoch,
            "step": self.step,
            "step_in_epoch": self.step_in_epoch,
            "epoch_totals": self.epoch_totals.to_dict(),
            "rng": rng,
            "config": self.config,
            "settings": self.settings.to_dict(),
            "history": self.history,
            "best": self.best,
            "world_size": self.dist.world_size,
            "precision": self.precision,
        }

    def save(self, name: str, rng: dict[str, Any] | None = None) -> Path | None:
        """Write ``checkpoints/<name>`` (rank 0 only) and return its path (None on other ranks)."""
        if not self.dist.is_main:
            return None
        return save_checkpoint(self.checkpoint_dir / name, self._state(rng or capture_rng({"augment": self.aug_gen})))

    def _restore(self, path: Path) -> None:
        state = load_checkpoint(path, map_location=self.device)
        check_resumable(state, path, self.config, self.meta)
        try:
            self.model.load_state_dict(state.get("train_model", state["model"]))
            if self.ema is not None:
                if "train_model" not in state:
                    raise KeyError("train_model (the trained weights beside the average)")
                self.ema.load(state["model"], state["ema_updates"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.scheduler.load_state_dict(state["scheduler"])
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(f"checkpoint {path} does not fit this model / optimiser: {exc}") from exc
        self.epoch, self.step, self.step_in_epoch = int(state["epoch"]), int(state["step"]), int(state["step_in_epoch"])
        self.history = state["history"]
        self.best = state.get("best", self.best)
        self.epoch_totals = EpochTotals.from_checkpoint(state, path)
        if state.get("world_size", 1) != self.dist.world_size and self.step_in_epoch:
            log.warning("resuming mid-epoch with %d processes from a %d-process run: that epoch's order differs",
                        self.dist.world_size, state.get("world_size", 1))
        restore_rng(state["rng"], {"augment": self.aug_gen})
        msg = (f"resumed from {path}: epoch {self.epoch}, step {self.step} "
               f"(+{self.step_in_epoch} batches into the epoch)")
        log.info(msg)
        if self.dist.is_main:
            print(msg)

    # -- one step ----------------------------------------------------------------------------------
    def _train_step(self, raw: Mapping[str, Any]) -> float:
        batch = self._pair_recipe(to_device(raw, self.device))
        image_t, image_prev = batch["image_t"], batch["image_prev"]
        if self.augment is not None:
            image_t, image_prev = self.augment(image_t, image_prev, depth=batch["depth"], generator=self.aug_gen)
        x = model_input(self.inputs, image_t, image_prev, self.flow_backend, self.flow_norm, batch)
        drop = draw_mask(x.shape[0], self.settings.image_drop_prob, self.aug_gen)
        if drop is not None:
            if isinstance(batch.get("has_prev"), torch.Tensor):
                drop = drop & batch["has_prev"].to(drop.device).bool()
            x = blank_images(x, drop)
        if self.precision == "bf16":
            x = x.contiguous(memory_format=torch.channels_last)
        with autocast(self.device, self.precision):
            pred = self.net(x, K=batch_intrinsics(batch, self.device))
        loss = self.loss_fn(pred.float(), batch["depth"], batch["valid"]) + self._ground_term(batch) \
            + self._tilt_term(batch)
        if not torch.isfinite(loss):
            raise ConfigError(
                f"training loss became {float(loss.detach())} at step {self.step}: lower trainer.lr "
                f"(now {self.optimizer.param_groups[0]['lr']:.3g}) or set trainer.grad_clip_norm"
            )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.settings.grad_clip_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.settings.grad_clip_norm)
        self.optimizer.step()
        self.scheduler.step()
        if self.ema is not None:
            self.ema.update(self.model)
        return float(loss.detach())

    def _ground_term(self, batch: Mapping[str, Any]) -> torch.Tensor | float:
        """Return ``ground_weight`` times the ground mask's loss of the last forward pass (0 without a mask)."""
        logit = pop_ground_logit(self.model)
        if logit is None or self.settings.ground_weight == 0:
            return 0.0
        if "class_id" not in batch:
            raise DataError("the model has a vertical world (model.vertical_world) whose ground mask is trained on "
                            "per-pixel classes (class_id), which the training data lacks; train on the virtual city, "
                            "or set trainer.ground_weight=0")
        return self.settings.ground_weight * ground_loss(logit, batch["class_id"])

    def _tilt_term(self, batch: Mapping[str, Any]) -> torch.Tensor | float:
        """Return ``tilt_weight`` times the road tilt's loss of the last forward pass (0 without a tilt head, or
        without ``road_tilt`` in the batch)."""
        tilt = pop_tilt(self.model)
        if tilt is None or self.settings.tilt_weight == 0 or "road_tilt" not in batch:
            return 0.0
        return self.settings.tilt_weight * tilt_loss(tilt, batch["road_tilt"], float(MAX_TILT))

    def _pair_recipe(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Return ``batch`` with the settings' mirrored, motionless, recoloured and zoomed pairs (no draws at p = 0)."""
        n = batch["image_t"].shape[0]
        flip = draw_mask(n, self.settings.hflip_prob, self.aug_gen)
        if flip is not None:
            batch = hflip_pairs(batch, flip)
        static = draw_mask(n, self.settings.static_pair_prob, self.aug_gen)
        if static is not None:
            batch = static_pairs(batch, static)
        recolour = draw_mask(n, self.settings.recolour_prob, self.aug_gen)
        if recolour is not None:
            batch = recolour_pairs(batch, recolour, self.aug_gen)
        zoom = draw_mask(n, self.settings.zoom_prob, self.aug_gen)
        if zoom is not None:
            batch = zoom_pairs(batch, zoom, self.aug_gen, self.settings.max_zoom)
        return batch

    # -- validation --------------------------------------------------------------------------------
    def validate(self, val_set: Dataset) -> dict[str, float]:
        """Return ``{"loss": ..., <metrics>...}`` of the current weights (their average with ``ema_decay``) on
        ``val_set`` (rank 0 runs it)."""
        losses: list[tuple[float, int]] = []

        def add_loss(batch, pred, image_t, image_prev):
            losses.append((float(self.loss_fn(pred, batch["depth"], batch["valid"])), pred.shape[0]))

        model = self.model if self.ema is None else self.ema.module
        model.eval()
        loader = make_loader(val_set, self.settings.batch_size, self.settings.num_workers)
        evaluator = self.evaluator if self.evaluator is not None else _NullEvaluator()
        try:
            metrics = evaluate_model(model, loader, evaluator, self.flow_backend, self.flow_norm, self.device,
                                     precision=self.precision, on_batch=add_loss, desc="validate",
                                     progress=self.settings.progress)
        finally:
            self.model.train()
        n = sum(c for _, c in losses)
        return {"loss": sum(v * c for v, c in losses) / n, **metrics}

    # -- the loop ----------------------------------------------------------------------------------
    def fit(
        self, train_set: Dataset, val_set: Dataset | None = None, description: str = "the training data"
    ) -> TrainResult:
        """Train for ``settings.epochs`` (from a checkpoint when ``settings.resume`` says so); return the result.

        Raises:
            DataError: for an empty training set, or image-only data with a flow model.
            CheckpointError: when the checkpoint to resume from is missing, corrupt or from another config.
            ConfigError: when the loss becomes NaN or infinite.
            KeyboardInterrupt: after saving ``last.pt`` when the run is interrupted (Ctrl-C).
            TrainingStopped: a ``SystemExit`` with status 128 + the signal number, after saving ``last.pt``, when
                SIGTERM or SIGUSR1 stopped the run (:mod:`fcndepth.training.signals`).
        """
        s = self.settings
        if len(train_set) == 0:
            raise DataError(f"{description}: the training split is empty")
        check_data_for_inputs(train_set, self.inputs, description)
        sampler = ResumableSampler(train_set, self.dist.world_size, self.dist.rank, seed=self.seed)
        steps_per_epoch = math.ceil(sampler.num_samples / s.batch_size)
        total_steps = steps_per_epoch * s.epochs
        self.scheduler = build_scheduler(self.optimizer, s, total_steps)
        resume_from = resolve_resume(s.resume, self.checkpoint_dir)
        earlier = [n for n in ("last.pt", "best.pt") if (self.checkpoint_dir / n).is_file()]
        if resume_from is None and earlier and not s.overwrite:
            raise ConfigError(f"{self.out_dir} already holds checkpoints/{' and '.join(earlier)} of an earlier run, "
                              "which this fresh run would overwrite: continue it with trainer.resume=auto, train into "
                              "a new folder with hydra.run.dir=..., or replace them with trainer.overwrite=true")
        if resume_from is not None:
            self._restore(resume_from)
        if self.dist.is_main:
            print(f"training {self.meta.get('model_name')} on {self.device} with precision {self.precision}"
                  f"{' + channels_last' if self.precision == 'bf16' else ''}, {self.dist.world_size} process(es), "
                  f"{len(train_set)} frames, {steps_per_epoch} steps/epoch x {s.epochs} epochs")
        self.model.train()
        self._rng_now = capture_rng({"augment": self.aug_gen})
        self._total_steps, self._session = total_steps, (time.perf_counter(), self.step)
        self.tb = TensorBoardLog(self.out_dir / "tensorboard", bool(s.tensorboard) and self.dist.is_main)
        stop = StopOnSignal(self.dist, self.device)
        try:
            with stop:
                try:
                    while self.epoch < s.epochs:
                        self._run_epoch(train_set, sampler, steps_per_epoch, stop)
                        validated = None
                        if val_set is not None:
                            validated = self.epoch % s.val_every_epochs == 0 or self.epoch == s.epochs
                            if validated:
                                self._end_epoch_validation(val_set)
                        with stop.deferred():
                            self._save_epoch_end(validated)
                        stop.check()
                except (KeyboardInterrupt, TrainingStopped) as exc:
                    self._save_interrupted(exc, stop)
                    raise
        finally:
            self.tb.close()
        last = self.checkpoint_dir / "last.pt"
        best = self.checkpoint_dir / "best.pt"
        return TrainResult(self.history, last if last.is_file() else None, best if best.is_file() else None,
                           self.best["value"], self.epoch, self.step, self.precision)

    def _save_interrupted(self, exc: BaseException, stop: StopOnSignal) -> None:
        """Save ``last.pt`` (the state after the last whole step) for a run stopped by ``exc``, and say so."""
        with stop.deferred():  # a signal now must not cut this save short
            path = self.save("last.pt", self._rng_now)
        if self.dist.is_main:
            why = f"stopped by {exc.name}" if isinstance(exc, TrainingStopped) else "interrupted"
            print(f"\n{why}: saved {path} at epoch {self.epoch}, step {self.step}; "
                  f"continue with trainer.resume={path}", flush=True)
        if isinstance(exc, TrainingStopped):
            stop.call_previous(exc.signum)

    def _run_epoch(self, train_set: Dataset, sampler: ResumableSampler, steps_per_epoch: int,
                   stop: StopOnSignal) -> None:
        """Train the rest of the current epoch, stopping at a step boundary when ``stop`` says so."""
        s = self.settings
        sampler.set_epoch(self.epoch)
        sampler.set_start(self.step_in_epoch * s.batch_size)
        self.loader_gen.manual_seed(self.seed * 100_003 + self.epoch)
        loader = DataLoader(train_set, batch_size=s.batch_size, sampler=sampler, num_workers=s.num_workers,
                            generator=self.loader_gen, drop_last=False)
        bar = tqdm(loader, total=len(loader), initial=0, desc=f"epoch {self.epoch + 1}/{s.epochs}",
                   disable=not (s.progress and self.dist.is_main), dynamic_ncols=True, leave=False)
        if self.step_in_epoch == 0:
            self.epoch_totals = EpochTotals()
        totals = self.epoch_totals
        totals.restart_clock()
        for raw in bar:
            # Everything a checkpoint stores changes together inside one step, so that a stop signal (acted on
            # when the step ends) always saves the state of a whole number of steps.
            with stop.deferred():
                lr = self.optimizer.param_groups[0]["lr"]
                loss = self._train_step(raw)
                self.step += 1
                self.step_in_epoch += 1
                self._rng_now = capture_rng({"augment": self.aug_gen})
                totals.add(loss, raw["image_t"].shape[0])
                if self.step % s.log_every_steps == 0:
                    self.history["steps"].append({"step": self.step, "epoch": self.epoch + 1, "loss": loss,
                                                  "lr": lr})
                    self.tb.step(self.step, loss, lr)
                if s.checkpoint_every_steps and self.step % s.checkpoint_every_steps == 0 \
                        and self.step_in_epoch < steps_per_epoch:
                    self.save("last.pt")
            rate = totals.images * self.dist.world_size / max(totals.elapsed(), 1e-9)
            bar.set_postfix(loss=f"{loss:.4f}", lr=f"{lr:.2e}", img_s=f"{rate:.1f}", eta=self._eta())
            stop.check()
        bar.close()
        seconds = totals.elapsed()
        mean_loss = mean_over_processes(totals.mean_loss(), self.dist, self.device)
        with stop.deferred():  # the epoch counts as done with its record, or not at all
            self.epoch += 1
            self.step_in_epoch = 0
            self.history["epochs"].append({
                "epoch": self.epoch, "step": self.step, "train_loss": mean_loss,
                "lr": self.optimizer.param_groups[0]["lr"], "seconds": seconds,
                "images_per_s": totals.images * self.dist.world_size / max(seconds, 1e-9),
            })
        stop.check()

    def _eta(self) -> str:
        """Return the time the remaining optimiser steps of the whole run take at this session's pace (h:mm:ss)."""
        t0, step0 = self._session
        done = self.step - step0
        if done <= 0:
            return "?"
        left = (self._total_steps - self.step) * (time.perf_counter() - t0) / done
        return time.strftime("%H:%M:%S", time.gmtime(max(0.0, left)))

    def _end_epoch_validation(self, val_set: Dataset) -> None:
        if not self.dist.is_main:
            return
        results = self.validate(val_set)
        record = self.history["epochs"][-1]
        record.update({f"val_{k}": v for k, v in results.items()})
        shown = ", ".join(f"{k} {results[k]:.4f}" for k in ("loss", "abs_rel", "delta1") if k in results)
        print(f"epoch {self.epoch}/{self.settings.epochs}: train loss {record['train_loss']:.4f}, val {shown}, "
              f"{record['images_per_s']:.1f} images/s, training left {self._eta()}")

    def _save_epoch_end(self, validated: bool | None) -> None:
        """Write ``last.pt`` (and ``best.pt`` when the monitored value improved) and ``history.json``.

        ``validated`` is None without a validation split (the training loss is monitored), else whether
        this epoch was validated (an epoch without validation cannot become the best one).
        """
        if not self.dist.is_main:
            return
        record = self.history["epochs"][-1]
        self.tb.epoch(record)
        key = "train_loss" if validated is None else f"val_{self.settings.monitor}"
        better = False
        if validated is not False:
            if key not in record:
                raise ConfigError(f"trainer.monitor={self.settings.monitor!r} is not a validation value; "
                                  f"known: {sorted(k[4:] for k in record if k.startswith('val_'))}")
            value = float(record[key])
            maximise = self.settings.monitor_mode == "max" and validated is not None
            best = self.best["value"]
            better = best is None or (value > best if maximise else value < best)
            if better:
                self.best = {"value": value, "epoch": self.epoch, "key": key}
        rng = capture_rng({"augment": self.aug_gen})
        self.save("last.pt", rng)
        if better:
            self.save("best.pt", rng)
        write_json_atomic(self.out_dir / "history.json", self.history)


class _NullEvaluator:
    """Stands in for a DepthEvaluator when validation computes the loss only."""

    def reset(self) -> None:
        """Do nothing."""

    def update(self, pred, gt, valid, names) -> None:
        """Do nothing."""

    def compute(self) -> dict[str, float]:
        """Return no metrics."""
        return {}
