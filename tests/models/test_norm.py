"""``model.norm``: normalisation layers in the zoo's FCN (none, batch, instance, IBN-Net's half-instance).

References are numpy float64 (per-image and per-batch standardisation by hand), properties that hold only with
per-image normalisation (invariance to the input's contrast), and a checkpoint round trip through a real file.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.checkpoint import load_model, save_checkpoint
from fcndepth.errors import ConfigError
from fcndepth.models.fcn import DepthFCN
from fcndepth.models.layers import IBN_STAGES, HalfInstanceNorm, norm_layer
from tests.training_helpers import SMALL_MODEL, meta

TINY = dict(widths=(4, 8, 8, 8, 16), decoder_widths=(8, 4))
EPS = 1e-5


def _standardise(x: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """Return ``x`` minus its mean over ``axes``, divided by sqrt(biased variance + eps) (float64)."""
    mean = x.mean(axis=axes, keepdims=True)
    var = x.var(axis=axes, keepdims=True)
    return (x - mean) / np.sqrt(var + EPS)


class TestHalfInstanceNorm:
    def test_against_numpy(self) -> None:
        torch.manual_seed(0)
        x = torch.randn(3, 6, 5, 7) * 3 + 2
        out = HalfInstanceNorm(6).train()(x).detach().double().numpy()
        ref = x.double().numpy()
        # First 3 channels: per image and channel (over H, W); last 3: per channel over the batch (B, H, W).
        np.testing.assert_allclose(out[:, :3], _standardise(ref[:, :3], (2, 3)), atol=1e-5)
        np.testing.assert_allclose(out[:, 3:], _standardise(ref[:, 3:], (0, 2, 3)), atol=1e-5)

    def test_odd_channels_split(self) -> None:
        layer = HalfInstanceNorm(5)
        assert layer.split == 2 and layer.inorm.num_features == 2 and layer.bnorm.num_features == 3
        assert layer(torch.randn(2, 5, 4, 4)).shape == (2, 5, 4, 4)

    def test_instance_half_ignores_the_rest_of_the_batch(self) -> None:
        torch.manual_seed(1)
        layer = HalfInstanceNorm(4).train()
        a = torch.randn(2, 4, 6, 6)
        b = a.clone()
        b[1] = b[1] * 5 + 3  # another second image
        out_a, out_b = layer(a), layer(b)
        assert torch.allclose(out_a[0, :2], out_b[0, :2], atol=1e-6)  # instance half: image 0 unchanged
        assert not torch.allclose(out_a[0, 2:], out_b[0, 2:], atol=1e-3)  # batch half: it moved


class TestNormLayer:
    @pytest.mark.parametrize(("norm", "instance", "kind"), [
        ("none", False, None), ("batch", True, torch.nn.BatchNorm2d), ("instance", False, torch.nn.InstanceNorm2d),
        ("ibn", True, HalfInstanceNorm), ("ibn", False, torch.nn.BatchNorm2d),
    ])
    def test_kinds(self, norm: str, instance: bool, kind) -> None:
        layers = norm_layer(norm, 8, instance)
        assert (layers == []) if kind is None else (len(layers) == 1 and type(layers[0]) is kind)

    def test_unknown_norm_names_the_field(self) -> None:
        with pytest.raises(ConfigError, match="model.norm.*group"):
            DepthFCN(norm="group", **TINY)


class TestDepthFCNNorm:
    def test_none_keeps_the_paper_keys(self) -> None:
        # The keys every checkpoint before the option has: conv weights and biases only.
        keys = list(DepthFCN(**TINY).state_dict())
        assert keys == [f"enc{i}.0.{p}" for i in range(1, 6) for p in ("weight", "bias")] + [
            f"{m}.{p}" for m in ("up1.0", "up2.0", "up3") for p in ("weight", "bias")]

    def test_ibn_layout(self) -> None:
        net = DepthFCN(norm="ibn", **TINY)
        kinds = [type(getattr(net, f"enc{i}")[1]) for i in range(1, 6)]
        assert kinds == [HalfInstanceNorm] * IBN_STAGES + [torch.nn.BatchNorm2d] * (5 - IBN_STAGES)
        assert type(net.up1[1]) is torch.nn.BatchNorm2d and type(net.up2[1]) is torch.nn.BatchNorm2d
        assert not isinstance(net.up3, torch.nn.Sequential)  # the score layer stays bare

    def test_instance_norm_is_blind_to_contrast(self) -> None:
        # conv(a·x) = a·conv(x) + bias, and a per-image standardisation removes any a > 0: with instance
        # normalisation after every layer the depth does not change when the frame's contrast does.
        torch.manual_seed(2)
        x = torch.rand(2, 3, 32, 64)
        net = DepthFCN(inputs="image", norm="instance", **TINY).eval()
        with torch.no_grad():
            assert torch.allclose(net(x), net(0.25 * x), rtol=1e-3)
        paper = DepthFCN(inputs="image", **TINY).eval()
        for p in paper.up3.parameters():  # weights big enough that the output depends on the input
            torch.nn.init.normal_(p, std=0.5)
        with torch.no_grad():
            assert not torch.allclose(paper(x), paper(0.25 * x), rtol=1e-3)

    def test_prior_still_starts_at_the_flat_road(self) -> None:
        # The residual's last layer starts near zero, so the untrained normalised net predicts the prior.
        torch.manual_seed(3)
        x = torch.rand(1, 5, 64, 128)
        plain = DepthFCN(camera_channels=True, ground_prior=True, **TINY).eval()
        ibn = DepthFCN(camera_channels=True, ground_prior=True, norm="ibn", **TINY).eval()
        with torch.no_grad():
            assert torch.allclose(plain(x), ibn(x), rtol=0.05)

    def test_torchscript_matches_eager(self) -> None:
        torch.manual_seed(4)
        net = DepthFCN(norm="ibn", **TINY).eval()
        x = torch.rand(1, 5, 32, 64)
        with torch.no_grad():
            assert torch.allclose(torch.jit.script(net)(x), net(x), atol=1e-6)

    def test_checkpoint_round_trip_keeps_running_statistics(self, tmp_path) -> None:
        torch.manual_seed(5)
        cfg = {**SMALL_MODEL, "norm": "ibn"}
        net = DepthFCN(**{k: v for k, v in cfg.items() if k != "_target_"}).train()
        for _ in range(3):  # move the batch-norm running statistics away from their initial values
            net(torch.rand(2, 5, 32, 64) * 2)
        net.eval()
        path = save_checkpoint(tmp_path / "c.pt", {"model": net.state_dict(), "model_config": cfg, "meta": meta(),
                                                   "epoch": 1})
        loaded, _ = load_model(path)
        assert loaded.norm == "ibn" and not loaded.training
        x = torch.rand(1, 5, 32, 64)
        with torch.no_grad():
            assert torch.equal(loaded(x), net(x))
        assert not torch.equal(loaded.enc4[1].running_mean, torch.zeros_like(loaded.enc4[1].running_mean))
