"""The trainer: real learning, exact resume, Ctrl-C and kill safety, bad input, schedule, sampler, RNG capture."""

from __future__ import annotations

import math
import random
import re

import numpy as np
import pytest
import torch

from fcndepth.checkpoint import load_checkpoint, save_checkpoint
from fcndepth.device import cpu_has_fast_bf16
from fcndepth.errors import CheckpointError, ConfigError, DataError
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.losses import LogRMSELoss
from fcndepth.training.optim import lr_factor
from fcndepth.training.rng import capture_rng, restore_rng
from fcndepth.training.sampling import ResumableSampler
from fcndepth.training.settings import TrainerSettings
from fcndepth.training.trainer import Trainer
from tests.training_helpers import (
    SMALL_MODEL,
    BrightnessJitter,
    InterruptAt,
    PairDataset,
    assert_same_weights,
    history_without_timing,
    make_trainer,
    meta,
)


class RecordingFlow:
    """A zero flow that records whether each pair it is given is motionless and which K it came with."""

    def __init__(self) -> None:
        self.static: list[bool] = []
        self.cx: list[float] = []

    def __call__(self, image_t, image_prev, batch=None):
        self.static += [bool(torch.equal(a, b)) for a, b in zip(image_t, image_prev)]
        self.cx += batch["K"][:, 0, 2].tolist()
        return torch.zeros(image_t.shape[0], 2, *image_t.shape[-2:])


class TestPairRecipe:
    def test_static_pairs_reach_the_flow_backend(self, tmp_path):
        for p, expect in ((1.0, {True}), (0.0, {False})):
            trainer = make_trainer(tmp_path / str(p), epochs=1, static_pair_prob=p)
            trainer.flow_backend = flow = RecordingFlow()
            trainer.fit(PairDataset(4))
            assert set(flow.static) == expect

    def test_recoloured_pairs_reach_the_flow_backend_with_new_colours(self, tmp_path):
        class RecordingFrames(RecordingFlow):
            def __call__(self, image_t, image_prev, batch=None):
                self.frames = [*getattr(self, "frames", []), image_t.clone()]
                return super().__call__(image_t, image_prev, batch)

        seen = {}
        for p in (0.0, 1.0):
            trainer = make_trainer(tmp_path / str(p), epochs=1, recolour_prob=p)
            trainer.flow_backend = flow = RecordingFrames()
            trainer.fit(PairDataset(4))
            seen[p] = torch.cat(flow.frames)
        assert seen[0.0].shape == seen[1.0].shape
        assert not torch.allclose(seen[0.0], seen[1.0], atol=1e-3)  # every pair recoloured
        # Recolouring keeps each pixel's brightest channel's value (HSV V) unless the saturation was clipped.
        assert float((seen[1.0].amax(1) - seen[0.0].amax(1)).abs().mean()) < 0.05

    def test_blanked_images_reach_the_network_and_motionless_pairs_keep_theirs(self, tmp_path):
        seen = []

        def record(module, args):
            seen.append(args[0].detach().clone())

        for static in (0.0, 1.0):
            seen.clear()
            trainer = make_trainer(tmp_path / str(static), epochs=1, image_drop_prob=1.0, static_pair_prob=static)
            hook = trainer.model.register_forward_pre_hook(record)
            trainer.fit(PairDataset(4))
            hook.remove()
            rgb = torch.cat([x[:, :3] for x in seen[:2]])  # the training steps, before validation
            flat = rgb.amax(dim=(2, 3)) - rgb.amin(dim=(2, 3))
            if static == 0.0:
                assert float(flat.max()) < 1e-6  # every pair with motion: a flat grey image
            else:
                assert float(flat.min()) > 0.1  # motionless pairs keep their image (nothing else to read)

    def test_image_drop_needs_a_flow_model(self, tmp_path):
        from fcndepth.models.fcn import DepthFCN

        with pytest.raises(ConfigError, match="image_drop_prob"):
            Trainer(model=DepthFCN(inputs="image", widths=(4, 4, 4, 4, 4)), loss_fn=LogRMSELoss(0.5, 200.0),
                    settings=TrainerSettings(image_drop_prob=0.5), flow_backend=None,
                    flow_norm=FlowNormalization(), device=torch.device("cpu"), out_dir=tmp_path, meta=meta(),
                    model_config=SMALL_MODEL)

    def test_mirrored_pairs_come_with_mirrored_k(self, tmp_path):
        trainer = make_trainer(tmp_path, epochs=2, hflip_prob=0.5)
        trainer.flow_backend = flow = RecordingFlow()
        trainer.fit(PairDataset(4))
        # PairDataset's c_x is W / 2 = 32 on a 64 px grid: mirrored it is 63 - 32 = 31.
        assert set(flow.cx) == {32.0, 31.0}

    def test_zoomed_pairs_come_with_zoomed_k(self, tmp_path):
        trainer = make_trainer(tmp_path, epochs=1, zoom_prob=1.0, max_zoom=1.5)
        trainer.flow_backend = flow = RecordingFlow()
        trainer.fit(PairDataset(4))
        # Every pair zoomed by s in (1, 1.5]: c_x = s (32 - x0 + 0.5) - 0.5 moves off 32 (x0 = 0 would need s = 1).
        assert flow.cx and all(c != 32.0 for c in flow.cx)


class TestTensorBoard:
    def test_event_file_holds_the_history(self, tmp_path):
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        trainer = make_trainer(tmp_path, epochs=2, tensorboard=True)
        result = trainer.fit(PairDataset(4), PairDataset(2, seed=1))
        acc = EventAccumulator(str(tmp_path / "tensorboard"))
        acc.Reload()
        losses = [(e.step, e.value) for e in acc.Scalars("train/loss")]
        expect = [(r["step"], r["loss"]) for r in result.history["steps"]]
        assert [s for s, _ in losses] == [s for s, _ in expect]
        np.testing.assert_allclose([v for _, v in losses], [v for _, v in expect], rtol=1e-6)
        val = [e.value for e in acc.Scalars("val/loss")]
        np.testing.assert_allclose(val, [r["val_loss"] for r in result.history["epochs"]], rtol=1e-6)

    def test_off_by_default_writes_nothing(self, tmp_path):
        make_trainer(tmp_path, epochs=1).fit(PairDataset(2))
        assert not (tmp_path / "tensorboard").exists()


class TestLearning:
    @pytest.mark.slow
    def test_overfits_a_few_frames(self, tmp_path):
        trainer = make_trainer(tmp_path, epochs=30, batch_size=4, lr=1e-2, lr_milestones=[0.8], lr_gamma=0.3)
        result = trainer.fit(PairDataset(4))
        epochs = result.history["epochs"]
        first, last = epochs[0]["train_loss"], epochs[-1]["train_loss"]
        assert first > 1.0  # the untrained net predicts about 10 m for depths of 2-128 m
        assert last < first / 6, (first, last)
        assert result.steps_done == 30 and result.epochs_done == 30

    def test_validation_each_epoch_and_best_checkpoint(self, tmp_path):
        trainer = make_trainer(tmp_path, epochs=3)
        result = trainer.fit(PairDataset(4), PairDataset(2, seed=1))
        assert [e["epoch"] for e in result.history["epochs"]] == [1, 2, 3]
        assert all("val_loss" in e for e in result.history["epochs"])
        best = load_checkpoint(result.best_path)
        val = [e["val_loss"] for e in result.history["epochs"]]
        assert best["epoch"] == 1 + int(np.argmin(val))
        assert best["best"]["value"] == pytest.approx(min(val))
        last = load_checkpoint(result.last_path)
        assert last["epoch"] == 3 and last["step"] == 6 and last["step_in_epoch"] == 0
        assert (tmp_path / "history.json").is_file()


    @pytest.mark.skipif(not cpu_has_fast_bf16(), reason="this CPU has no fast bf16")
    def test_auto_precision_trains_in_bf16_channels_last(self, tmp_path, capsys):
        trainer = make_trainer(tmp_path, epochs=2, precision="auto")
        result = trainer.fit(PairDataset(4))
        assert result.precision == "bf16" and "precision bf16 + channels_last" in capsys.readouterr().out
        assert trainer.model.enc1[0].weight.is_contiguous(memory_format=torch.channels_last)
        assert trainer.model.enc1[0].weight.dtype == torch.float32  # autocast, not a bf16 model
        assert all(math.isfinite(s["loss"]) for s in result.history["steps"])


class TestResume:
    @pytest.mark.parametrize("stop_at_step", [5, 6], ids=["halfway_epoch_boundary", "mid_epoch"])
    def test_resume_ends_with_the_uninterrupted_weights(self, tmp_path, stop_at_step):
        # 4 epochs x 2 steps. Calls 5 (first step of epoch 3, i.e. the halfway checkpoint) and 6 (mid-epoch).
        data = PairDataset(4)
        full = make_trainer(tmp_path / "full", augment=BrightnessJitter())
        full.fit(data)

        cut = make_trainer(tmp_path / "cut", loss_fn=InterruptAt(stop_at_step), augment=BrightnessJitter())
        with pytest.raises(KeyboardInterrupt):
            cut.fit(data)
        saved = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
        assert saved["step"] == stop_at_step - 1
        assert saved["step_in_epoch"] == (stop_at_step - 1) % 2

        resumed = make_trainer(tmp_path / "cut", augment=BrightnessJitter(), model_seed=123, resume="auto")
        result = resumed.fit(data)
        assert result.steps_done == 8
        assert_same_weights(resumed.model, full.model)
        # The loss history continues where it stopped, one entry per step.
        assert [s["step"] for s in result.history["steps"]] == list(range(1, 9))

    def test_a_killed_run_loses_only_the_steps_since_its_last_checkpoint(self, tmp_path):
        # 8 frames, batch 2: 4 steps an epoch; last.pt every 3 steps; killed during step 4.
        trainer = make_trainer(tmp_path, epochs=2, checkpoint_every_steps=3, loss_fn=InterruptAt(4, RuntimeError))
        with pytest.raises(RuntimeError):
            trainer.fit(PairDataset(8))
        saved = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
        assert saved["step"] == 3 and saved["epoch"] == 0 and saved["step_in_epoch"] == 3

    @pytest.mark.parametrize("interruption", ["killed", "ctrl_c"])
    def test_a_resumed_epoch_records_the_uninterrupted_history(self, tmp_path, interruption):
        # 8 frames, batch 2: 4 steps an epoch, 3 epochs, last.pt every 3 steps. Killed during step 7 (resumed
        # from step 6, half-way through epoch 2) or Ctrl-C during step 7 (saved at step 6 too).
        data, opts = PairDataset(8), {"epochs": 3, "checkpoint_every_steps": 3, "augment": BrightnessJitter()}
        full = make_trainer(tmp_path / "full", **opts)
        full.fit(data)
        expected = history_without_timing(tmp_path / "full" / "history.json")

        exc = RuntimeError if interruption == "killed" else KeyboardInterrupt
        with pytest.raises(exc):
            make_trainer(tmp_path / "cut", loss_fn=InterruptAt(7, exc), **opts).fit(data)
        saved = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
        assert (saved["epoch"], saved["step_in_epoch"], saved["epoch_totals"]["steps"]) == (1, 2, 2)
        make_trainer(tmp_path / "cut", model_seed=123, resume="auto", **opts).fit(data)

        got = history_without_timing(tmp_path / "cut" / "history.json")
        assert got == expected  # exact: the same steps give the same losses, summed in the same order
        # The epoch's loss is the mean of its steps' losses (an independent reading of the same history).
        epoch2 = [s["loss"] for s in got["steps"] if s["epoch"] == 2]
        assert got["epochs"][1]["train_loss"] == pytest.approx(sum(epoch2) / 4, rel=1e-12)
        # With no validation split the training loss picks best.pt, so it must be the same checkpoint.
        best = [load_checkpoint(tmp_path / run / "checkpoints" / "best.pt")["best"] for run in ("full", "cut")]
        assert best[0] == best[1]

    def test_epoch_totals_must_match_the_step_count(self, tmp_path):
        with pytest.raises(RuntimeError):
            make_trainer(tmp_path, epochs=1, checkpoint_every_steps=2, loss_fn=InterruptAt(3, RuntimeError)) \
                .fit(PairDataset(8))
        path = tmp_path / "checkpoints" / "last.pt"
        state = load_checkpoint(path)
        state["epoch_totals"]["steps"] = 1
        save_checkpoint(path, {k: v for k, v in state.items() if k not in ("format", "version")})
        with pytest.raises(CheckpointError, match=r"last.pt: epoch_totals count 1 steps but step_in_epoch is 2"):
            make_trainer(tmp_path, epochs=1, resume="auto").fit(PairDataset(8))

    def test_resume_auto_without_checkpoint_starts_fresh(self, tmp_path):
        result = make_trainer(tmp_path, epochs=1, resume="auto").fit(PairDataset(2))
        assert result.steps_done == 1

    def test_missing_resume_checkpoint(self, tmp_path):
        with pytest.raises(CheckpointError, match="checkpoint not found: .*nope.pt"):
            make_trainer(tmp_path, resume=str(tmp_path / "nope.pt")).fit(PairDataset(2))

    def test_corrupt_resume_checkpoint(self, tmp_path):
        bad = tmp_path / "bad.pt"
        bad.write_bytes(b"not a zip archive at all")
        with pytest.raises(CheckpointError, match="corrupt or unreadable checkpoint .*bad.pt"):
            make_trainer(tmp_path, resume=str(bad)).fit(PairDataset(2))

    def test_resume_from_another_config_fails(self, tmp_path):
        make_trainer(tmp_path, epochs=1, config_hash="aaaa").fit(PairDataset(2))
        with pytest.raises(CheckpointError, match="config hash aaaa, this run has bbbb"):
            make_trainer(tmp_path, epochs=2, config_hash="bbbb", resume="auto").fit(PairDataset(2))


class TestExistingRunFolder:
    """A fresh run never silently replaces the checkpoints of an earlier run in its folder (issue 16, defect 3)."""

    @staticmethod
    def _finished_run(folder) -> dict[str, bytes]:
        make_trainer(folder, epochs=2).fit(PairDataset(2))
        return {n: (folder / "checkpoints" / n).read_bytes() for n in ("last.pt", "best.pt")}

    @pytest.mark.parametrize("kept", [("last.pt", "best.pt"), ("best.pt",), ("last.pt",)])
    def test_a_fresh_run_refuses_and_names_the_ways_on(self, tmp_path, kept):
        before = self._finished_run(tmp_path)
        for name in {"last.pt", "best.pt"} - set(kept):
            (tmp_path / "checkpoints" / name).unlink()
        with pytest.raises(ConfigError, match=rf"{re.escape(str(tmp_path))} already holds "
                                              rf"checkpoints/{' and '.join(kept)} of an earlier run.*"
                                              r"trainer.resume=auto.*hydra.run.dir=.*trainer.overwrite=true"):
            make_trainer(tmp_path, epochs=1, model_seed=1).fit(PairDataset(2))
        for name in kept:
            assert (tmp_path / "checkpoints" / name).read_bytes() == before[name]

    def test_overwrite_true_replaces_them(self, tmp_path):
        self._finished_run(tmp_path)
        result = make_trainer(tmp_path, epochs=1, model_seed=1, overwrite=True).fit(PairDataset(2))
        assert result.epochs_done == 1 and result.steps_done == 1
        assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["epoch"] == 1

    def test_resume_auto_continues_it(self, tmp_path):
        self._finished_run(tmp_path)
        result = make_trainer(tmp_path, epochs=3, resume="auto").fit(PairDataset(2))
        assert result.steps_done == 3 and [s["step"] for s in result.history["steps"]] == [1, 2, 3]
        assert load_checkpoint(tmp_path / "checkpoints" / "last.pt")["epoch"] == 3

    def test_an_empty_or_new_folder_trains(self, tmp_path):
        (tmp_path / "checkpoints").mkdir()
        assert make_trainer(tmp_path, epochs=1).fit(PairDataset(2)).steps_done == 1


class TestBadInput:
    def test_image_only_data_for_a_flow_model(self, tmp_path):
        with pytest.raises(DataError, match="takes 'image\\+flow' but .* has no previous frames"):
            make_trainer(tmp_path).fit(PairDataset(2, has_prev=False))

    def test_empty_training_set(self, tmp_path):
        with pytest.raises(DataError, match="training split is empty"):
            make_trainer(tmp_path).fit(PairDataset(0))

    def test_nan_loss(self, tmp_path):
        with pytest.raises(ConfigError, match="training loss became nan at step 0: lower trainer.lr"):
            make_trainer(tmp_path, loss_fn=lambda p, d, v: (p * math.nan).mean()).fit(PairDataset(2))

    @pytest.mark.parametrize(("field", "value", "match"), [
        ("optimizer", "rmsprop", "trainer.optimizer: expected one of"),
        ("epochs", 0, "trainer.epochs must be >= 1"),
        ("lr_milestones", [0.9, 0.5], "increasing fractions"),
        ("precision", "fp16", "trainer.precision"),
        ("lr", -1.0, "trainer.lr must be > 0"),
        ("hflip_prob", 1.5, "trainer.hflip_prob must be in"),
        ("static_pair_prob", -0.1, "trainer.static_pair_prob must be in"),
        ("overwrite", "yes", "trainer.overwrite: expected true or false, got 'yes'"),
    ])
    def test_settings_are_checked(self, field, value, match):
        with pytest.raises(ConfigError, match=match):
            TrainerSettings(**{field: value})

    def test_unknown_setting_fails(self):
        with pytest.raises(TypeError, match="epochz"):
            TrainerSettings(epochz=3)


class TestSchedule:
    def test_step_schedule_hand_computed(self):
        f = lr_factor(TrainerSettings(lr_schedule="step", lr_milestones=(0.5, 0.75), lr_gamma=0.1), total_steps=100)
        assert [f(0), f(49), f(50), f(74), f(75), f(99)] == pytest.approx([1, 1, 0.1, 0.1, 0.01, 0.01])

    def test_cosine_and_warmup(self):
        f = lr_factor(TrainerSettings(lr_schedule="cosine", lr_min_factor=0.0, warmup_steps=4), total_steps=100)
        assert f(0) == pytest.approx(0.25 * 1.0)
        assert f(50) == pytest.approx(0.5)
        assert f(100) == pytest.approx(0.0, abs=1e-12)

    def test_sgd_lr_decays_during_training(self, tmp_path):
        trainer = make_trainer(tmp_path, epochs=4, optimizer="sgd", lr=1e-3, lr_milestones=[0.5], lr_gamma=0.1)
        result = trainer.fit(PairDataset(4))
        lrs = [s["lr"] for s in result.history["steps"]]
        assert lrs == pytest.approx([1e-3] * 4 + [1e-4] * 4)


class TestSampler:
    def test_start_offset_is_the_tail_of_the_epoch_order(self):
        data = PairDataset(10)
        s = ResumableSampler(data, seed=3)
        s.set_epoch(2)
        full = list(s)
        s.set_start(4)
        assert list(s) == full[4:] and len(s) == 6
        assert sorted(full) == list(range(10))

    def test_processes_share_the_epoch(self):
        data = PairDataset(10)
        shares = []
        for rank in range(2):
            s = ResumableSampler(data, num_replicas=2, rank=rank, seed=0)
            s.set_epoch(1)
            shares.append(list(s))
        assert len(shares[0]) == len(shares[1]) == 5
        assert sorted(shares[0] + shares[1]) == list(range(10))


def test_rng_capture_restore_round_trip():
    gen = torch.Generator().manual_seed(5)
    state = capture_rng({"g": gen})
    first = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen))
    restore_rng(state, {"g": gen})
    again = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen))
    torch.testing.assert_close(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    assert first[2] == again[2]
    torch.testing.assert_close(first[3], again[3])
