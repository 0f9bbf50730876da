"""The per-image CPU references of the speed benchmark: one per corruption class, chosen by class, or a function
corruption's own."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fcndepth.augment.pair import PairCorruption, PairFunction
from fcndepth.augment.photometric import gamma_correct
from fcndepth.augment.registry import build_corruption
from fcndepth.errors import ConfigError
from fcndepth.speed.references import REFERENCES, frame_only, has_reference, reference_for

CORRUPTIONS = sorted(p.stem for p in (Path(__file__).resolve().parents[2] / "conf" / "corruption").glob("*.yaml"))


@pytest.mark.parametrize("name", CORRUPTIONS)
def test_every_configured_corruption_has_a_reference(name: str) -> None:
    try:
        c = build_corruption(name)
    except ConfigError:  # a swept corruption: no preset, only severities
        c = build_corruption(name, severity=3)
    assert has_reference(c) and (isinstance(c, PairFunction) or type(c) in REFERENCES)
    frame = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)  # taller than a rain drop
    depth = np.linspace(80.0, 3.0, 64)[:, None].repeat(96, 1)
    label, fn = reference_for(c, depth, np.zeros((64, 96)), seed=0)
    out = fn(frame)
    assert isinstance(label, str) and label
    assert out.shape == frame.shape and out.dtype == np.uint8


def test_darken_and_gamma_match_the_formula() -> None:
    frame = np.arange(0, 256, 4, dtype=np.uint8).reshape(4, 16, 1).repeat(3, axis=2)
    x = frame.astype(np.float64) / 255.0
    dark = build_corruption("paper_dark")
    _, fn = reference_for(dark, np.ones((4, 16)), np.zeros((4, 16)))
    want = np.clip(np.rint(dark.gain * x ** dark.gamma * 255.0), 0, 255)
    np.testing.assert_allclose(fn(frame).astype(np.float64), want, atol=1)
    gamma = build_corruption("gamma", severity=3)
    _, fn = reference_for(gamma, np.ones((4, 16)), np.zeros((4, 16)))
    np.testing.assert_allclose(fn(frame).astype(np.float64), np.clip(np.rint(x ** gamma.gamma * 255.0), 0, 255),
                               atol=1)


def test_a_class_without_a_reference_is_a_config_error() -> None:
    class Unlisted(PairCorruption):
        pass

    with pytest.raises(ConfigError, match="no per-image reference for Unlisted"):
        reference_for(Unlisted(), np.ones((2, 2)), np.zeros((2, 2)))


def test_frame_only_references_need_no_scene_and_the_others_say_what_they_need() -> None:
    frame = np.full((4, 16, 3), 128, dtype=np.uint8)
    _, fn = reference_for(build_corruption("contrast", severity=2))
    np.testing.assert_array_equal(fn(frame), frame)  # a flat frame keeps its mean under any contrast factor
    with pytest.raises(ConfigError, match="reference for PairHaze needs the frame's depth and fog field"):
        reference_for(build_corruption("haze", severity=1))


def test_a_function_corruption_has_the_reference_its_yaml_names_or_none() -> None:
    frame = np.arange(0, 256, 4, dtype=np.uint8).reshape(4, 16, 1).repeat(3, axis=2)
    plain = PairFunction(gamma_correct, gamma=2.0)
    assert not has_reference(plain) and frame_only(plain)
    with pytest.raises(ConfigError, match="no per-image reference for the corruption function gamma_correct"):
        reference_for(plain)

    def squared(im: np.ndarray, gamma: float) -> np.ndarray:
        return np.clip(np.rint((im / 255.0) ** gamma * 255.0), 0, 255).astype(np.uint8)

    label, fn = reference_for(PairFunction(gamma_correct, reference=squared, gamma=2.0))
    assert label == "squared"
    np.testing.assert_array_equal(fn(frame), squared(frame, 2.0))
