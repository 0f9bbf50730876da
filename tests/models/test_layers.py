"""``fcndepth.models.layers.ReLU``: the bfloat16 bit-pattern path equals torch's ReLU; other cases are torch's."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from fcndepth.models.fast import FastDepthFCN
from fcndepth.models.layers import ReLU

SPECIAL = [-0.0, -1.0, 0.0, 2.0, 1e-40, -1e-40, 3.0e38, -3.0e38, float("inf"), -float("inf"), 0.5, -0.25]


@pytest.mark.parametrize("inplace", [True, False])
def test_bfloat16_values_equal_torch_relu(inplace):
    x = torch.cat([torch.tensor(SPECIAL), torch.randn(10_000) * 100]).to(torch.bfloat16)
    expected = torch.relu(x)
    source = x.clone()
    with torch.no_grad():
        out = ReLU(inplace=inplace)(source)
    assert out.dtype == torch.bfloat16
    # Equal as numbers (-0.0 comes out +0.0) and never negative.
    assert torch.equal(out.float(), expected.float())
    assert not bool((out.view(torch.int16) < 0).any())
    assert (out.data_ptr() == source.data_ptr()) is inplace
    if not inplace:
        assert torch.equal(source, x)


def test_negative_nan_bits_become_zero_and_positive_nan_stays():
    bits = torch.tensor([0x7FC0, -0x0040], dtype=torch.int16)  # +NaN, then a NaN with the sign bit set
    x = bits.view(torch.bfloat16).clone()
    with torch.no_grad():
        out = ReLU()(x)
    assert torch.isnan(out[0]) and out[1].item() == 0.0


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.float16])
def test_other_dtypes_take_torch_relu(dtype):
    x = torch.tensor([-0.0, -1.0, 2.0, float("nan")], dtype=dtype)
    out = ReLU(inplace=False)(x)
    assert torch.equal(torch.signbit(out), torch.signbit(torch.relu(x)))  # torch keeps -0.0
    assert torch.allclose(out, torch.relu(x), equal_nan=True)


def test_gradients_take_torch_relu():
    x = torch.tensor([-1.0, 0.5, 2.0], dtype=torch.bfloat16, requires_grad=True)
    y = ReLU(inplace=False)(x)
    y.float().sum().backward()
    assert x.grad.tolist() == [0.0, 1.0, 1.0]


def test_bf16_model_output_equals_torch_relu_model():
    torch.manual_seed(0)
    ours = FastDepthFCN(widths=(8, 8, 16, 16, 32), decoder_widths=(16, 8)).eval()
    plain = FastDepthFCN(widths=(8, 8, 16, 16, 32), decoder_widths=(16, 8)).eval()
    plain.load_state_dict(ours.state_dict())
    for module in list(plain.modules()):
        for child_name, child in list(module.named_children()):
            if isinstance(child, ReLU):
                setattr(module, child_name, nn.ReLU(inplace=True))
    assert not any(isinstance(m, ReLU) for m in plain.modules())
    x = torch.rand(2, 5, 32, 64)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        assert torch.equal(ours(x), plain(x))
