"""``model.style_aug``: feature-statistics augmentation in the encoder (MixStyle, DSU).

References are float64 numpy (per-image channel statistics by hand, then the papers' formulas), facts that a
wrong implementation breaks (the restyled features carry exactly the mixed mean and spread), and the contract
with the rest of the project: nothing changes in evaluation, in the state-dict keys or under TorchScript.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.models.fcn import DepthFCN
from fcndepth.models.layers import StyleAugment, mix_style, style_noise

TINY = dict(widths=(4, 8, 8, 8, 16), decoder_widths=(8, 4))
EPS = 1e-6


def _stats(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mu = x.mean(axis=(2, 3), keepdims=True)
    return mu, np.sqrt(x.var(axis=(2, 3), keepdims=True) + EPS)


def _features(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    # Each image its own brightness and contrast per channel, as rendered frames differ.
    scale = torch.rand(4, 3, 1, 1, generator=g) * 3 + 0.5
    shift = torch.randn(4, 3, 1, 1, generator=g) * 2
    return torch.randn(4, 3, 6, 9, generator=g) * scale + shift


class TestMixStyle:
    def test_against_numpy(self) -> None:
        x = _features()
        lam = torch.tensor([0.0, 0.25, 1.0, 0.6])
        perm = torch.tensor([2, 0, 3, 1])
        out = mix_style(x, lam, perm).double().numpy()
        xd = x.double().numpy()
        mu, sig = _stats(xd)
        w = lam.double().numpy()[:, None, None, None]
        p = perm.numpy()
        ref = (xd - mu) / sig * (w * sig + (1 - w) * sig[p]) + (w * mu + (1 - w) * mu[p])
        np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)

    def test_image_takes_its_partners_style_at_weight_zero(self) -> None:
        x = _features(1)
        out = mix_style(x, torch.zeros(4), torch.tensor([1, 2, 3, 0])).double().numpy()
        mu_out, sig_out = _stats(out)
        mu_in, sig_in = _stats(x.double().numpy())
        np.testing.assert_allclose(mu_out, mu_in[[1, 2, 3, 0]], atol=1e-5)
        np.testing.assert_allclose(sig_out, sig_in[[1, 2, 3, 0]], rtol=1e-4)
        # The content (the standardised pattern) stays the image's own.
        z_out = (out - mu_out) / sig_out
        z_in = (x.double().numpy() - mu_in) / sig_in
        np.testing.assert_allclose(z_out, z_in, atol=1e-4)

    def test_weight_one_keeps_the_features(self) -> None:
        x = _features(2)
        torch.testing.assert_close(mix_style(x, torch.ones(4), torch.tensor([3, 2, 1, 0])), x, atol=1e-5, rtol=1e-5)

    def test_statistics_carry_no_gradient(self) -> None:
        # As in MixStyle, the mixed statistics are constants: a batch mixed with itself (lam 1) has the
        # gradient of the identity, (x - mu) / sig * sig + mu with mu, sig detached.
        x = _features(3).requires_grad_(True)
        mix_style(x, torch.ones(4), torch.arange(4)).sum().backward()
        torch.testing.assert_close(x.grad, torch.ones_like(x))


class TestStyleNoise:
    def test_against_numpy(self) -> None:
        x = _features(4)
        g = torch.Generator().manual_seed(9)
        z_mu, z_sig = torch.randn(4, 3, 1, 1, generator=g), torch.randn(4, 3, 1, 1, generator=g) * 0.3
        out = style_noise(x, z_mu, z_sig).double().numpy()
        xd = x.double().numpy()
        mu, sig = _stats(xd)
        s_mu = np.sqrt(mu.var(axis=0, keepdims=True) + EPS)
        s_sig = np.sqrt(sig.var(axis=0, keepdims=True) + EPS)
        ref = (xd - mu) / sig * (sig + z_sig.double().numpy() * s_sig) + (mu + z_mu.double().numpy() * s_mu)
        np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)

    def test_zero_noise_keeps_the_features(self) -> None:
        x = _features(5)
        z = torch.zeros(4, 3, 1, 1)
        torch.testing.assert_close(style_noise(x, z, z), x, atol=1e-5, rtol=1e-5)

    def test_mean_moves_by_the_batch_spread(self) -> None:
        # One unit of noise on the mean moves channel c of every image by the spread of that channel's means.
        x = _features(6)
        ones, zeros = torch.ones(4, 3, 1, 1), torch.zeros(4, 3, 1, 1)
        out = style_noise(x, ones, zeros).double().numpy()
        mu_in, _ = _stats(x.double().numpy())
        mu_out, _ = _stats(out)
        np.testing.assert_allclose(mu_out - mu_in, np.broadcast_to(mu_in.std(axis=0, keepdims=True), mu_in.shape),
                                   rtol=1e-4)


class TestStyleAugment:
    @pytest.mark.parametrize("mode", ["mixstyle", "dsu"])
    def test_training_restyles_evaluation_does_not(self, mode: str) -> None:
        x = _features(7)
        aug = StyleAugment(mode, p=1.0).train()
        torch.manual_seed(0)
        out = aug(x)
        assert out.shape == x.shape and not torch.allclose(out, x, atol=1e-3)
        torch.manual_seed(0)
        torch.testing.assert_close(aug(x), out)  # the draws come from torch's generator, so runs repeat
        assert aug.eval()(x) is x

    @pytest.mark.parametrize(("mode", "p", "batch"), [("none", 1.0, 4), ("dsu", 0.0, 4), ("mixstyle", 1.0, 1)])
    def test_identity_cases(self, mode: str, p: float, batch: int) -> None:
        x = _features(8)[:batch]
        assert StyleAugment(mode, p).train()(x) is x

    def test_probability_is_per_call(self) -> None:
        x = _features(9)
        aug = StyleAugment("dsu", p=0.3).train()
        torch.manual_seed(1)
        changed = sum(aug(x) is not x for _ in range(400))
        assert 90 < changed < 150  # 120 expected; a binomial(400, 0.3) lies outside this with p < 1e-3

    @pytest.mark.parametrize(("kwargs", "field"), [({"mode": "adain"}, "model.style_aug"),
                                                    ({"mode": "dsu", "p": 1.5}, "model.style_aug_p")])
    def test_bad_options_name_the_field(self, kwargs: dict, field: str) -> None:
        with pytest.raises(ConfigError, match=field):
            StyleAugment(**kwargs)


class TestInTheNetwork:
    def test_no_weights_and_the_same_keys(self) -> None:
        plain = DepthFCN(**TINY)
        styled = DepthFCN(style_aug="dsu", **TINY)
        assert list(styled.state_dict()) == list(plain.state_dict())

    def test_evaluation_equals_the_plain_network(self) -> None:
        torch.manual_seed(0)
        plain = DepthFCN(camera_channels=True, ground_prior=True, **TINY).eval()
        styled = DepthFCN(camera_channels=True, ground_prior=True, style_aug="mixstyle", style_aug_p=1.0, **TINY)
        for p in styled.parameters():
            torch.nn.init.normal_(p, std=0.3)
        plain.load_state_dict(styled.state_dict())
        x = torch.rand(3, 5, 32, 64)
        styled.train()
        torch.manual_seed(2)
        trained_view = styled(x)
        assert not torch.allclose(trained_view, plain(x))  # training restyles the encoder features
        torch.testing.assert_close(styled.eval()(x), plain(x))

    @pytest.mark.parametrize("mode", ["mixstyle", "dsu"])
    def test_torchscript_matches_eager(self, mode: str) -> None:
        net = DepthFCN(style_aug=mode, style_aug_p=1.0, **TINY)
        scripted = torch.jit.script(net)
        x = torch.rand(2, 5, 32, 64)
        torch.manual_seed(3)
        eager = net.train()(x)
        torch.manual_seed(3)
        torch.testing.assert_close(scripted.train()(x), eager)
        torch.testing.assert_close(scripted.eval()(x), net.eval()(x))
