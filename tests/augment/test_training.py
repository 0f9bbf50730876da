"""PairAugment: the identity config, the robust composition, probabilities, determinism, config errors."""

from __future__ import annotations

from importlib.resources import files

import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from fcndepth.augment.training import PairAugment
from fcndepth.errors import ConfigError


def _load(name: str):
    return OmegaConf.load(str(files("fcndepth.conf") / "augment" / f"{name}.yaml"))


def test_none_yaml_is_identity(images):
    aug = instantiate(_load("none"))
    assert isinstance(aug, PairAugment) and aug.ops == ()
    out_t, out_prev = aug(images, images[[1, 2, 0]], depth=None, generator=torch.Generator().manual_seed(0))
    assert out_t is images and torch.equal(out_prev, images[[1, 2, 0]])


def test_robust_yaml_builds_and_is_deterministic(images):
    aug = instantiate(_load("robust"))
    assert len(aug.ops) >= 5
    runs = [aug(images, images, generator=torch.Generator().manual_seed(7)) for _ in range(2)]
    assert torch.equal(runs[0][0], runs[1][0]) and torch.equal(runs[0][1], runs[1][1])
    for out in runs[0]:
        assert out.shape == images.shape and float(out.min()) >= 0 and float(out.max()) <= 1


def test_probability_one_applies_to_every_pair_with_shared_parameters(images):
    aug = PairAugment([{"name": "darken", "p": 1.0, "ranges": {"gain": [0.2, 0.8], "gamma": [1.0, 2.0]}}])
    out_t, out_prev = aug(images, images.clone(), generator=torch.Generator().manual_seed(1))
    assert torch.equal(out_t, out_prev)
    # One (gain, gamma) for the call: out = gain * in ** gamma recovers the same gain on every image.
    ratio = out_t.amax(dim=(1, 2, 3)) / images.amax(dim=(1, 2, 3))
    assert not torch.allclose(out_t, images)
    assert float(ratio.min()) >= 0.2 - 1e-6


def test_probability_selects_a_subset(images):
    x = torch.cat([images] * 10)  # 30 pairs
    aug = PairAugment([{"name": "gaussian_blur", "p": 0.5, "ranges": {"radius_px": [2.0, 2.0]}}])
    out, _ = aug(x, x, generator=torch.Generator().manual_seed(0))
    changed = (out != x).flatten(1).any(1)
    assert 0 < int(changed.sum()) < 30


def test_integer_ranges_draw_integers(images):
    aug = PairAugment([{"name": "jpeg", "p": 1.0, "ranges": {"quality": [10, 12]}}])
    draws = {aug.ops[0].draw(torch.Generator().manual_seed(s))["quality"] for s in range(20)}
    assert draws <= {10, 11, 12} and all(isinstance(q, int) for q in draws)


def test_config_errors():
    with pytest.raises(ConfigError, match=r"augment op: unknown corruption 'blur'; known:"):
        PairAugment([{"name": "blur", "p": 0.5}])
    with pytest.raises(ConfigError, match=r"augment.darken.p: expected a value in \[0, 1\], got 2"):
        PairAugment([{"name": "darken", "p": 2, "ranges": {"gain": [0.2, 0.5], "gamma": [1, 2]}}])
    with pytest.raises(ConfigError, match=r"unexpected keyword argument 'radius'"):
        PairAugment([{"name": "gaussian_blur", "p": 0.5, "ranges": {"radius": [1, 2]}}])
    with pytest.raises(ConfigError, match=r"augment.gaussian_blur.ranges.radius_px: expected low <= high"):
        PairAugment([{"name": "gaussian_blur", "p": 0.5, "ranges": {"radius_px": [3, 1]}}])


def test_augment_group_composes_and_instantiates(compose_cfg, images):
    for option in ("none", "robust"):
        aug = instantiate(compose_cfg([f"augment={option}"]).augment)
        assert isinstance(aug, PairAugment)
        out_t, _ = aug(images, images, depth=None, generator=torch.Generator().manual_seed(0))
        assert out_t.shape == images.shape
