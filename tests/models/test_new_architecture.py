"""docs/interfaces.md, "A new architecture": the worked example (one module, one yaml) builds and trains as shown."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fcndepth.errors import ShapeError
from fcndepth.losses import LogRMSELoss
from fcndepth.models.layers import Encoder
from fcndepth.models.protocol import DepthModel
from tests.doc_examples import PAGE
from tests.doc_examples import example_blocks as doc_example_blocks

SECTION = "## A new architecture: one module plus one yaml"


def example_blocks() -> dict[str, str]:
    """Return the section's ```python and ```yaml blocks, by language."""
    return doc_example_blocks(SECTION)


@pytest.fixture
def example_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> torch.nn.Module:
    """Return the example built from its yaml (written to ``tmp_path``) by ``hydra.utils.instantiate``."""
    blocks = example_blocks()
    yaml_path = tmp_path / "example.yaml"
    yaml_path.write_text(blocks["yaml"], encoding="utf-8")
    cfg = OmegaConf.load(yaml_path)
    # The module lives under the name the yaml gives it, as if it were the file fcndepth/models/<name>.py.
    module_name = str(cfg._target_).rsplit(".", 1)[0]
    module = types.ModuleType(module_name)
    exec(compile(blocks["python"], f"{PAGE}:{module_name}", "exec"), module.__dict__)
    monkeypatch.setitem(sys.modules, module_name, module)
    torch.manual_seed(0)
    return instantiate(cfg)


def test_builds_a_depth_model_on_the_shared_encoder(example_model: torch.nn.Module) -> None:
    assert isinstance(example_model, DepthModel) and isinstance(example_model, Encoder)
    assert example_model.trainable and example_model.num_ch_enc == (16, 32, 64, 64, 128)
    keys = list(example_model.state_dict())
    assert keys[:10] == list(Encoder(example_model.in_channels, example_model.num_ch_enc).state_dict())


def test_maps_to_depth_in_range(example_model: torch.nn.Module) -> None:
    x = torch.rand(2, example_model.in_channels, 32, 64)
    with torch.no_grad():
        depth = example_model.eval()(x)
    assert depth.shape == (2, 1, 32, 64) and depth.dtype == torch.float32
    assert float(depth.min()) >= example_model.min_depth_m and float(depth.max()) <= example_model.max_depth_m
    with pytest.raises(ShapeError, match="H and W must be multiples of 16"):
        example_model(torch.rand(1, example_model.in_channels, 24, 32))


def test_trains_a_step(example_model: torch.nn.Module) -> None:
    model = example_model.train()
    x = torch.rand(2, model.in_channels, 32, 64)
    gt = torch.rand(2, 1, 32, 64) * 30 + 2
    loss = LogRMSELoss(model.min_depth_m, model.max_depth_m)(model(x), gt, torch.ones_like(gt, dtype=torch.bool))
    loss.backward()
    assert all(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in model.parameters())
