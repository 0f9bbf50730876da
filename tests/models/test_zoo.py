"""Every model variant in conf/model/ (globbed, so a new yaml is tested the day it is added)."""

from __future__ import annotations

import inspect
from importlib.resources import files

import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fcndepth.losses import LogRMSELoss
from fcndepth.models.inputs import input_channels
from fcndepth.models.layers import Encoder
from fcndepth.models.protocol import DepthModel

MODEL_DIR = files("fcndepth.conf") / "model"
MODEL_NAMES = sorted(p.name[: -len(".yaml")] for p in MODEL_DIR.iterdir() if p.name.endswith(".yaml"))
H, W = 32, 64


def build(name: str) -> torch.nn.Module:
    """Instantiate conf/model/<name>.yaml on its own (model yamls interpolate nothing outside themselves)."""
    node = OmegaConf.load(str(MODEL_DIR / f"{name}.yaml"))
    return instantiate(OmegaConf.create({"model": node}).model)


def kitti_like_intrinsics(batch: int) -> torch.Tensor:
    K = torch.tensor([[60.0, 0.0, W / 2], [0.0, 60.0, H / 2 - 2.0], [0.0, 0.0, 1.0]])
    return K.expand(batch, 3, 3).clone()


class TinyDepthSet(torch.utils.data.Dataset):
    """Three frames with known depths, for baselines that fit on a training set."""

    def __len__(self) -> int:
        return 3

    def __getitem__(self, i: int) -> dict:
        depth = torch.full((1, H, W), 5.0 + 5.0 * i)
        return {"depth": depth, "valid": torch.ones(1, H, W, dtype=torch.bool)}


def ready(name: str) -> torch.nn.Module:
    model = build(name)
    if hasattr(model, "fit"):
        model.fit(TinyDepthSet())
    return model


def test_default_models_exist() -> None:
    for name in ("fcn_flow", "fcn_image", "fcn_flow_skip", "median_depth", "ground_plane"):
        assert name in MODEL_NAMES
    assert any(n.startswith("fcn_") and n not in ("fcn_flow", "fcn_image", "fcn_flow_skip") for n in MODEL_NAMES)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_contract_attributes(name: str) -> None:
    model = build(name)
    assert model.inputs in ("image", "image+flow")
    assert model.in_channels == input_channels(model.inputs)
    assert 0 < model.min_depth_m < model.max_depth_m
    assert isinstance(model.trainable, bool)
    assert model.trainable == any(True for _ in model.parameters())


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_satisfies_the_depth_model_protocol(name: str) -> None:
    model = build(name)
    assert isinstance(model, DepthModel)
    # isinstance checks the names only; the signature is the contract's forward(x, K=None).
    params = inspect.signature(model.forward).parameters
    assert list(params)[:2] == ["x", "K"] and params["K"].default is None


def test_protocol_rejects_a_module_without_the_contract() -> None:
    assert not isinstance(Encoder(3, (4, 4, 8, 8, 16)), DepthModel)
    assert not isinstance(torch.nn.Conv2d(3, 1, 1), DepthModel)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_maps_to_positive_depth(name: str) -> None:
    model = ready(name).eval()
    x = torch.rand(2, model.in_channels, H, W)
    with torch.no_grad():
        depth = model(x, K=kitti_like_intrinsics(2))
    assert depth.shape == (2, 1, H, W)
    assert depth.dtype == torch.float32
    assert bool(torch.isfinite(depth).all()) and bool((depth > 0).all())
    assert float(depth.min()) >= model.min_depth_m and float(depth.max()) <= model.max_depth_m


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_trains_a_step(name: str) -> None:
    model = ready(name).train()
    if not model.trainable:
        assert not list(model.parameters())
        return
    torch.manual_seed(0)
    x = torch.rand(2, model.in_channels, H, W)
    gt = torch.rand(2, 1, H, W) * 30 + 2
    before = [p.detach().clone() for p in model.parameters()]
    loss = LogRMSELoss(model.min_depth_m, model.max_depth_m)(model(x), gt, torch.ones_like(gt, dtype=torch.bool))
    assert bool(torch.isfinite(loss)) and float(loss.detach()) > 0
    optimiser = torch.optim.SGD(model.parameters(), lr=0.1)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    changed = [not torch.equal(b, p.detach()) for b, p in zip(before, model.parameters())]
    # Every parameter gets a gradient: no layer is left out of the graph (skip branches included).
    assert all(changed), [n for (n, _), c in zip(model.named_parameters(), changed) if not c]


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_composes_in_the_real_config(name: str, compose_cfg) -> None:
    cfg = compose_cfg([f"model={name}"])
    model, loss = instantiate(cfg.model), instantiate(cfg.loss)
    assert type(model) is type(build(name))
    # The default loss masks ground truth to the model's own range.
    assert (loss.min_depth_m, loss.max_depth_m) == (model.min_depth_m, model.max_depth_m)
