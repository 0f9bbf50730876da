"""``fcndepth.models.layers.Encoder``: the zoo's shared encoder, its features, channel list and state-dict keys."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from fcndepth.errors import ConfigError, ShapeError
from fcndepth.models.fast import FastDepthFCN
from fcndepth.models.fcn import DepthFCN
from fcndepth.models.layers import ENCODER_STRIDES, Encoder, conv3x3_relu

TINY = (2, 3, 4, 5, 6)


def tiny(**kwargs) -> Encoder:
    torch.manual_seed(0)
    return Encoder(3, TINY, **kwargs).eval()


class TestEncoder:
    def test_smoke(self) -> None:
        enc = tiny()
        assert enc.num_ch_enc == TINY and enc.strides == ENCODER_STRIDES == (2, 2, 2, 1, 2)
        assert enc.downsample == 16

    def test_cardinality(self) -> None:
        # By hand: strides 2, 2, 2, 1, 2 from 32×48 give 16×24, 8×12, 4×6, 4×6, 2×3.
        feats = tiny()(torch.rand(2, 3, 32, 48))
        assert [tuple(f.shape) for f in feats] == [(2, 2, 16, 24), (2, 3, 8, 12), (2, 4, 4, 6), (2, 5, 4, 6),
                                                  (2, 6, 2, 3)]

    def test_other_strides(self) -> None:
        enc = Encoder(3, TINY, strides=[1, 2, 1, 2, 1])
        assert enc.downsample == 4
        assert [tuple(f.shape[-2:]) for f in enc(torch.rand(1, 3, 8, 12))] == [(8, 12), (4, 6), (4, 6), (2, 3),
                                                                               (2, 3)]

    def test_layers_and_state_dict_keys(self) -> None:
        # The keys every checkpoint has: weights at index 0 (and 2 for separable stages) of each enc<i>.
        plain, separable = tiny(), tiny(separable=True)
        assert list(plain.state_dict()) == [f"enc{i}.0.{p}" for i in range(1, 6) for p in ("weight", "bias")]
        assert list(separable.state_dict()) == ["enc1.0.weight", "enc1.0.bias"] + [
            f"enc{i}.{j}.{p}" for i in range(2, 6) for j in (0, 2) for p in ("weight", "bias")]
        convs = [m for m in plain.modules() if isinstance(m, nn.Conv2d)]
        assert [(c.in_channels, c.out_channels, c.kernel_size, c.stride[0]) for c in convs] == [
            (3, 2, (3, 3), 2), (2, 3, (3, 3), 2), (3, 4, (3, 3), 2), (4, 5, (3, 3), 1), (5, 6, (3, 3), 2)]
        assert separable.enc2[0].groups == 2 and separable.enc2[2].kernel_size == (1, 1)
        assert sum(isinstance(m, nn.ReLU) for m in plain.modules()) == 5
        assert sum(isinstance(m, nn.ReLU) for m in separable.modules()) == 9

    def test_features_are_the_relu_of_each_stage(self) -> None:
        enc, x = tiny(), torch.randn(1, 3, 16, 16)
        f = enc.features(x)
        torch.testing.assert_close(f[0], torch.relu(enc.enc1[0](x)))
        torch.testing.assert_close(f[4], torch.relu(enc.enc5[0](f[3])))
        assert all(bool((t >= 0).all()) for t in f)

    def test_exception(self) -> None:
        with pytest.raises(ConfigError, match="model.widths: expected 5 positive integers"):
            Encoder(3, (4, 4, 8))
        with pytest.raises(ConfigError, match="encoder strides: expected 5 positive integers"):
            Encoder(3, TINY, strides=(2, 2, 0, 1, 2))
        with pytest.raises(ShapeError, match=r"expected shape \(B, 3, H, W\)"):
            tiny()(torch.rand(1, 5, 32, 32))
        with pytest.raises(ShapeError, match="H and W must be multiples of 16"):
            tiny()(torch.rand(1, 3, 24, 32))

    def test_noncontiguous(self) -> None:
        enc, x = tiny(), torch.rand(1, 3, 32, 64)
        y = x.transpose(-1, -2).contiguous().transpose(-1, -2)
        assert not y.is_contiguous()
        for a, b in zip(enc(y), enc(x)):
            torch.testing.assert_close(a, b)

    def test_gradcheck(self) -> None:
        torch.manual_seed(0)
        enc = Encoder(2, (2, 2, 2, 2, 2)).double()
        x = torch.rand(1, 2, 16, 16, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda t: enc(t)[-1], (x,))

    @pytest.mark.filterwarnings("ignore:.*deprecated:DeprecationWarning")
    def test_torchscript(self) -> None:
        enc, x = tiny(separable=True), torch.rand(1, 3, 32, 48)
        for a, b in zip(torch.jit.script(enc)(x), enc(x)):
            torch.testing.assert_close(a, b)

    def test_conv3x3_relu_separable_layout(self) -> None:
        block = conv3x3_relu(4, 6, stride=2, separable=True)
        assert [type(m) for m in block] == [nn.Conv2d, nn.ReLU, nn.Conv2d, nn.ReLU]
        assert block(torch.rand(1, 4, 8, 8)).shape == (1, 6, 4, 4)


def test_the_zoo_differs_only_in_decoders() -> None:
    """DepthFCN and FastDepthFCN are Encoders: with the same stage weights their features are the same."""
    widths = (8, 8, 16, 16, 32)
    fcn = DepthFCN(widths=widths).eval()
    fast = FastDepthFCN(widths=widths, decoder_widths=(16, 8)).eval()
    reference = Encoder(5, widths).eval()
    for model in (fcn, fast):
        assert isinstance(model, Encoder) and model.num_ch_enc == widths
        encoder_keys = [k for k in model.state_dict() if k.startswith("enc")]
        assert encoder_keys == list(reference.state_dict())
        model.load_state_dict(reference.state_dict(), strict=False)
    x = torch.rand(1, 5, 32, 64)
    with torch.no_grad():
        for a, b, c in zip(fcn.features(x), fast.features(x), reference(x)):
            assert torch.equal(a, c) and torch.equal(b, c)
