"""``fcndepth.speed.relu``: the bfloat16 bit-pattern ReLU equals torch's; ``swap_relu`` and where it is applied."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

import fcndepth.speed.backends as backends
from fcndepth.inference import apply_precision, prepare_model
from fcndepth.models.fast import FastDepthFCN
from fcndepth.models.fcn import DepthFCN
from fcndepth.speed.relu import Bf16ReLU, swap_relu
from tests.speed.nets import TinyDepthNet

SPECIAL = [-0.0, -1.0, 0.0, 2.0, 1e-40, -1e-40, 3.0e38, -3.0e38, float("inf"), -float("inf"), 0.5, -0.25]
TINY = (8, 8, 16, 16, 32)


def tiny_models() -> list[nn.Module]:
    torch.manual_seed(0)
    return [
        DepthFCN(widths=TINY, skip=True).eval(),
        FastDepthFCN(widths=TINY, decoder_widths=(16, 8)).eval(),
        FastDepthFCN(widths=TINY, decoder_widths=(16, 8), separable=True).eval(),
    ]


def relus(model: nn.Module) -> list[nn.Module]:
    return [m for m in model.modules() if isinstance(m, nn.ReLU)]


class TestBf16ReLU:
    @pytest.mark.parametrize("inplace", [True, False])
    def test_bfloat16_values_equal_torch_relu(self, inplace: bool) -> None:
        x = torch.cat([torch.tensor(SPECIAL), torch.randn(10_000) * 100]).to(torch.bfloat16)
        expected = torch.relu(x)
        source = x.clone()
        with torch.no_grad():
            out = Bf16ReLU(inplace=inplace)(source)
        assert out.dtype == torch.bfloat16
        # Equal as numbers (-0.0 comes out +0.0) and never negative.
        assert torch.equal(out.float(), expected.float())
        assert not bool((out.view(torch.int16) < 0).any())
        assert (out.data_ptr() == source.data_ptr()) is inplace
        if not inplace:
            assert torch.equal(source, x)

    def test_negative_nan_bits_become_zero_and_positive_nan_stays(self) -> None:
        bits = torch.tensor([0x7FC0, -0x0040], dtype=torch.int16)  # +NaN, then a NaN with the sign bit set
        x = bits.view(torch.bfloat16).clone()
        with torch.no_grad():
            out = Bf16ReLU()(x)
        assert torch.isnan(out[0]) and out[1].item() == 0.0

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.float16])
    def test_other_dtypes_take_torch_relu(self, dtype: torch.dtype) -> None:
        x = torch.tensor([-0.0, -1.0, 2.0, float("nan")], dtype=dtype)
        out = Bf16ReLU(inplace=False)(x)
        assert torch.equal(torch.signbit(out), torch.signbit(torch.relu(x)))  # torch keeps -0.0
        assert torch.allclose(out, torch.relu(x), equal_nan=True)

    def test_gradients_take_torch_relu(self) -> None:
        x = torch.tensor([-1.0, 0.5, 2.0], dtype=torch.bfloat16, requires_grad=True)
        y = Bf16ReLU(inplace=False)(x)
        y.float().sum().backward()
        assert x.grad.tolist() == [0.0, 1.0, 1.0]

    @pytest.mark.filterwarnings("ignore:.*deprecated:DeprecationWarning")
    def test_script_and_trace_take_torch_relu(self) -> None:
        x = torch.tensor([-0.0, -1.0, 2.0], dtype=torch.bfloat16)
        module = nn.Sequential(Bf16ReLU(inplace=False))
        with torch.no_grad():
            for compiled in (torch.jit.script(module), torch.jit.trace(module, x)):
                out = compiled(x)
                assert torch.equal(torch.signbit(out), torch.signbit(torch.relu(x)))  # -0.0 kept: torch's path
                assert torch.equal(out, torch.relu(x))


class TestSwapReLU:
    @pytest.mark.parametrize("index", [0, 1, 2])
    def test_swaps_every_relu_keeping_inplace_and_state(self, index: int) -> None:
        model = tiny_models()[index]
        before = [m.inplace for m in relus(model)]
        state = copy.deepcopy(model.state_dict())
        assert before and swap_relu(model) is model
        assert [type(m) for m in relus(model)] == [Bf16ReLU] * len(before)
        assert [m.inplace for m in relus(model)] == before
        after = model.state_dict()
        assert list(after) == list(state) and all(torch.equal(after[k], state[k]) for k in state)

    def test_swapping_twice_changes_nothing(self) -> None:
        model = swap_relu(tiny_models()[0])
        swapped = relus(model)
        assert relus(swap_relu(model)) == swapped

    def test_nested_and_bare(self) -> None:
        nested = nn.Sequential(nn.Conv2d(1, 1, 1), nn.Sequential(nn.ReLU(), nn.Identity(), nn.ReLU(inplace=True)))
        swap_relu(nested)
        assert [type(m) for m in nested[1]] == [Bf16ReLU, nn.Identity, Bf16ReLU]
        assert [nested[1][0].inplace, nested[1][2].inplace] == [False, True]
        bare = nn.ReLU()
        assert type(swap_relu(bare)) is nn.ReLU

    @pytest.mark.parametrize("index", [0, 1, 2])
    def test_bf16_outputs_equal_nn_relu_model(self, index: int) -> None:
        plain = tiny_models()[index]
        swapped = swap_relu(copy.deepcopy(plain))
        x = torch.rand(2, 5, 32, 64)
        with torch.no_grad():
            with torch.autocast("cpu", dtype=torch.bfloat16):
                assert torch.equal(swapped(x), plain(x))
            xb = x.to(torch.bfloat16)
            # The documented differences (-0.0 made +0.0, sign-bit NaN made 0) are equal as numbers, or absent.
            assert torch.equal(swapped.to(torch.bfloat16)(xb), plain.to(torch.bfloat16)(xb))


class TestWhereApplied:
    @pytest.mark.parametrize("precision", ["fp32", "bf16"])
    def test_prepare_model_swaps_only_for_cpu_bf16(self, precision: str) -> None:
        model = prepare_model(tiny_models()[0].train(), torch.device("cpu"), precision)
        assert not model.training
        kinds = {type(m) for m in relus(model)}
        assert kinds == ({Bf16ReLU} if precision == "bf16" else {nn.ReLU})

    def test_other_devices_keep_nn_relu(self) -> None:
        # A device that is not the CPU (meta stands in for CUDA here): channels_last, torch's ReLU.
        model = apply_precision(tiny_models()[1].to("meta"), torch.device("meta"), "bf16")
        assert {type(m) for m in relus(model)} == {nn.ReLU}
        assert model.enc1[0].weight.is_contiguous(memory_format=torch.channels_last)

    @pytest.mark.parametrize("name", ["bf16_channels_last", "bf16_autocast_channels_last", "eager_fp32",
                                      "channels_last_fp32"])
    def test_eager_bf16_backends_swap_a_copy(self, name: str, monkeypatch: pytest.MonkeyPatch) -> None:
        swapped: list[nn.Module] = []

        def spy(model: nn.Module) -> nn.Module:
            swapped.append(model)
            return swap_relu(model)

        # This CPU may lack native bf16; the backends still run (slowly), which is all the wiring needs.
        monkeypatch.setattr(backends, "cpu_has_fast_bf16", lambda: True)
        monkeypatch.setattr(backends, "swap_relu", spy)
        model = nn.Sequential(TinyDepthNet(), nn.ReLU())
        runner = backends.prepare_backend(name, model, torch.rand(1, 5, 16, 24), threads=1)
        assert isinstance(runner, backends.Runner)
        assert len(swapped) == ("bf16" in name)
        assert all(m is not model for m in swapped) and type(model[1]) is nn.ReLU
