"""docs/interfaces.md, "A new corruption": the worked example (one function, one yaml) runs as the page shows."""

from __future__ import annotations

import csv
import doctest
import sys
import types
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from fcndepth.augment import registry
from fcndepth.augment.pair import PairFunction
from fcndepth.augment.registry import build_corruption, known_corruptions, severity_params
from fcndepth.augment.training import PairAugment
from fcndepth.errors import ConfigError, ShapeError
from fcndepth.options import load, options
from fcndepth.speed.references import frame_only, has_reference, reference_for
from fcndepth.tasks import run_task
from tests.augment.conftest import to_tensor
from tests.doc_examples import PAGE
from tests.doc_examples import example_blocks as doc_example_blocks

SECTION = "## A new corruption: one function plus one yaml"
NAME = "posterize"
UNREFERENCED = "posterize_unreferenced"  # the same yaml without its reference line


def example_blocks() -> dict[str, str]:
    """Return the section's ```python and ```yaml blocks, by language."""
    return doc_example_blocks(SECTION)


@pytest.fixture
def example(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[types.ModuleType]:
    """Return the example's module, registered as if its two files were in the project.

    The module lives under the name the yaml gives it (as the file ``augment/posterize.py`` would); the yaml, and a
    copy without ``reference``, lie in a corruption folder that the registry reads besides the installed one.
    """
    blocks = example_blocks()
    folder = tmp_path / "corruption"
    folder.mkdir()
    (folder / f"{NAME}.yaml").write_text(blocks["yaml"], encoding="utf-8")
    without = [line for line in blocks["yaml"].splitlines(keepends=True) if not line.startswith("reference:")]
    assert len(without) == len(blocks["yaml"].splitlines()) - 1
    (folder / f"{UNREFERENCED}.yaml").write_text("".join(without), encoding="utf-8")
    module_name = str(OmegaConf.load(folder / f"{NAME}.yaml").fn).rsplit(".", 1)[0]
    module = types.ModuleType(module_name)
    exec(compile(blocks["python"], f"{PAGE}:{module_name}", "exec"), module.__dict__)
    monkeypatch.setitem(sys.modules, module_name, module)

    def with_example(group: str) -> list[str]:
        return sorted([*options(group), NAME, UNREFERENCED])

    def load_example(group: str, name: str, cfg=None):
        return OmegaConf.load(folder / f"{name}.yaml") if name in (NAME, UNREFERENCED) else load(group, name, cfg)

    monkeypatch.setattr(registry, "options", with_example)
    monkeypatch.setattr(registry, "load", load_example)
    registry._load_spec.cache_clear()
    yield module
    registry._load_spec.cache_clear()


def _bits_mask(frames: list[np.ndarray], bits: int) -> np.ndarray:
    # Independent of kornia: keep the high bits of each 8-bit level with a bit mask, as Pillow's lookup table does.
    return (np.stack(frames) & np.uint8(0xFF << (8 - bits) & 0xFF)).astype(np.float32) / np.float32(255.0)


def _to_numpy(batch: torch.Tensor) -> np.ndarray:
    return batch.permute(0, 2, 3, 1).numpy()


def test_the_yaml_adds_a_corruption_with_five_sourced_levels(example: types.ModuleType) -> None:
    assert NAME in known_corruptions()
    spec = registry.corruption_spec(NAME)
    assert spec["_target_"] == "fcndepth.augment.pair.PairFunction" and spec["severity_source"]
    assert [severity_params(NAME, s) for s in range(1, 6)] == [{"bits": b} for b in (5, 4, 3, 2, 1)]
    assert doctest.testmod(example, verbose=False).failed == 0


@pytest.mark.parametrize("severity", [1, 2, 3, 4, 5])
def test_each_level_matches_a_numpy_bit_mask_on_both_frames(
    example: types.ModuleType, frames_uint8: list[np.ndarray], severity: int
) -> None:
    c = build_corruption(NAME, severity)
    assert isinstance(c, PairFunction) and c.fn is example.posterize
    bits = severity_params(NAME, severity)["bits"]
    image_t, image_prev = to_tensor(frames_uint8[:2]), to_tensor(frames_uint8[1:])
    out_t, out_prev = c(image_t, image_prev, generator=torch.Generator().manual_seed(0))
    assert out_t.shape == image_t.shape and out_t.dtype == torch.float32
    np.testing.assert_allclose(_to_numpy(out_t), _bits_mask(frames_uint8[:2], bits), rtol=0, atol=1e-6)
    np.testing.assert_allclose(_to_numpy(out_prev), _bits_mask(frames_uint8[1:], bits), rtol=0, atol=1e-6)
    levels = np.unique(np.rint(_to_numpy(out_t) * 255))
    assert len(levels) <= 2**bits


def test_both_frames_get_the_same_parameters(
    example: types.ModuleType, images: torch.Tensor, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[torch.Tensor, dict]] = []
    posterize = example.posterize

    def recording(image: torch.Tensor, **params: object) -> torch.Tensor:
        calls.append((image, params))
        return posterize(image, **params)

    monkeypatch.setattr(example, "posterize", recording)  # what the yaml's fn now resolves to
    image_t, image_prev = images[:2], images[1:]
    out_t, out_prev = build_corruption(NAME, 2)(image_t, image_prev)
    assert len(calls) == 2 and calls[0][0] is image_t and calls[1][0] is image_prev
    assert calls[0][1] == calls[1][1] == {"bits": 4}
    assert torch.equal(out_t, posterize(image_t, 4)) and torch.equal(out_prev, posterize(image_prev, 4))
    calls.clear()
    same_t, same_prev = build_corruption(NAME, bits=3)(image_t, image_t.clone())
    assert calls[0][1] == calls[1][1] == {"bits": 3} and torch.equal(same_t, same_prev)


def test_the_reference_is_pillow_and_agrees_exactly(example: types.ModuleType, frames_uint8: list[np.ndarray]) -> None:
    c = build_corruption(NAME, 3)
    assert has_reference(c) and frame_only(c)
    label, reference = reference_for(c)
    assert label == "posterize_reference"
    ours, _ = c(to_tensor(frames_uint8), to_tensor(frames_uint8))
    ours_u8 = np.rint(_to_numpy(ours) * 255).astype(np.uint8)
    for frame, mine in zip(frames_uint8, ours_u8, strict=True):
        np.testing.assert_array_equal(reference(frame), mine)


def test_errors_name_the_parameter(example: types.ModuleType, images: torch.Tensor) -> None:
    with pytest.raises(ConfigError, match=r"corruption 'posterize': posterize: got an unexpected keyword argument "
                                          r"'levels'"):
        build_corruption(NAME, levels=3)
    with pytest.raises(ConfigError, match=r"bits: expected a whole number in 1..8, got 2.5"):
        build_corruption(NAME, bits=2.5)(images, images)
    with pytest.raises(ConfigError, match=r"bits: expected a value in \[1, 8\], got 0"):
        build_corruption(NAME, bits=0)(images, images)
    with pytest.raises(ShapeError, match=r"image_t: expected a float image in \[0, 1\], got dtype torch.uint8"):
        build_corruption(NAME, 1)((images * 255).to(torch.uint8), images)
    with pytest.raises(ConfigError, match=r"fn: cannot import 'fcndepth.augment.nowhere.posterize'"):
        PairFunction("fcndepth.augment.nowhere.posterize", bits=2)


def test_a_training_op_draws_whole_bits(example: types.ModuleType, images: torch.Tensor) -> None:
    aug = PairAugment([{"name": NAME, "p": 1.0, "ranges": {"bits": [1, 2]}}])
    out_t, out_prev = aug(images, images.clone(), generator=torch.Generator().manual_seed(0))
    assert len(torch.unique(torch.round(out_t * 255))) <= 4 and torch.equal(out_t, out_prev)


def test_bench_corruptions_times_it_against_its_reference_or_says_none(example: types.ModuleType, compose_cfg) -> None:
    cfg = compose_cfg(["task=bench_corruptions", "task.height=32", "task.width=48", "task.batch_size=2",
                       "task.repeats=1", f"task.corruptions=[{NAME},{UNREFERENCED}]", "task.severities=[3]",
                       "device=cpu"])
    result = run_task(cfg)
    assert result["rows"] == 2
    with open(f"{cfg.paths.output_dir}/bench_corruptions.csv") as f:
        rows = {r["corruption"]: r for r in csv.DictReader(f)}
    assert rows[NAME]["reference"] == "posterize_reference" and float(rows[NAME]["speedup"]) > 0
    assert rows[UNREFERENCED]["reference"] == "no reference" and rows[UNREFERENCED]["speedup"] == ""
    assert float(rows[UNREFERENCED]["ours_ms"]) > 0
    assert f"{UNREFERENCED}@3" not in result["slower_than_reference"]
    with pytest.raises(ConfigError, match="no per-image reference for the corruption function posterize"):
        reference_for(build_corruption(UNREFERENCED, 1))
