"""``trainer.ema_decay``: the moving average of the weights, by hand and through the trainer (checkpoints, resume)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from fcndepth.checkpoint import load_checkpoint, load_model
from fcndepth.errors import ConfigError
from fcndepth.training.ema import WeightAverage
from fcndepth.training.settings import TrainerSettings
from tests.training_helpers import InterruptAt, PairDataset, assert_same_weights, make_trainer


def _net(value: float) -> nn.Module:
    net = nn.Sequential(nn.Conv2d(1, 2, 1), nn.BatchNorm2d(2))
    with torch.no_grad():
        for p in net.parameters():
            p.fill_(value)
        net[1].running_mean.fill_(value)
        net[1].running_var.fill_(value)
        net[1].num_batches_tracked.fill_(int(value))
    return net


class TestWeightAverage:
    def test_hand_computed(self) -> None:
        net = _net(1.0)
        avg = WeightAverage(net, decay=0.5)
        expected = 1.0
        for n, value in enumerate([3.0, 5.0, 7.0], start=1):
            net.load_state_dict(_net(value).state_dict())
            d = min(0.5, n / (n + 9))  # 0.1, 2/11, 0.25: below the decay of 0.5 while warming up
            assert avg.factor() == pytest.approx(d)
            avg.update(net)
            expected = d * expected + (1 - d) * value
            for name, t in avg.state_dict().items():
                if t.is_floating_point():
                    torch.testing.assert_close(t, torch.full_like(t, expected), msg=name)
        assert int(avg.state_dict()["1.num_batches_tracked"]) == 7  # integers are copied, not averaged
        assert avg.updates == 3

    def test_long_run_factor_is_the_decay(self) -> None:
        avg = WeightAverage(_net(0.0), decay=0.99)
        avg.updates = 10_000
        assert avg.factor() == 0.99

    def test_never_writes_the_trained_network(self) -> None:
        net = _net(2.0)
        avg = WeightAverage(net, decay=0.9)
        avg.update(_net(4.0))
        assert all(float(p.flatten()[0]) == 2.0 for p in net.parameters())
        assert not any(p.requires_grad for p in avg.module.parameters()) and not avg.module.training

    @pytest.mark.parametrize("decay", [0.0, 1.0, -0.5, 1.5])
    def test_bad_decay_names_the_field(self, decay: float) -> None:
        with pytest.raises(ConfigError, match="trainer.ema_decay"):
            TrainerSettings(ema_decay=decay)


class TestInTheTrainer:
    def test_checkpoints_give_the_average_to_inference(self, tmp_path) -> None:
        trainer = make_trainer(tmp_path, epochs=2, ema_decay=0.9)
        result = trainer.fit(PairDataset(4), PairDataset(2, seed=1))
        state = load_checkpoint(result.last_path)
        assert state["ema_updates"] == result.steps_done == 4
        assert_same_weights(trainer.ema.module, state["model"])
        assert_same_weights(trainer.model, state["train_model"])
        # The average differs from the last step's weights, and it is what load_model rebuilds.
        assert any(not torch.equal(a, b) for a, b in zip(state["model"].values(), state["train_model"].values()))
        model, _ = load_model(result.last_path)
        assert_same_weights(model, state["model"])

    def test_validation_scores_the_average(self, tmp_path) -> None:
        trainer = make_trainer(tmp_path, epochs=1, ema_decay=0.9)
        trainer.fit(PairDataset(4))
        val = PairDataset(2, seed=1)
        with_average = trainer.validate(val)["loss"]
        trainer.ema = None
        assert trainer.validate(val)["loss"] != with_average

    def test_resume_ends_with_the_uninterrupted_average(self, tmp_path) -> None:
        data = PairDataset(4)
        full = make_trainer(tmp_path / "full", ema_decay=0.8)
        full.fit(data)
        cut = make_trainer(tmp_path / "cut", ema_decay=0.8, loss_fn=InterruptAt(6))
        with pytest.raises(KeyboardInterrupt):
            cut.fit(data)
        resumed = make_trainer(tmp_path / "cut", ema_decay=0.8, model_seed=123, resume="auto")
        resumed.fit(data)
        assert_same_weights(resumed.model, full.model)
        assert_same_weights(resumed.ema.module, full.ema.module)
        assert resumed.ema.updates == full.ema.updates == 8
