"""Shared fixtures: the real sample data in ../shared/data and Hydra composition of the real config."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch
from hydra import initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, open_dict

from tests.hydra_helpers import compose_run

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"


@pytest.fixture(autouse=True, scope="session")
def _one_intra_op_thread() -> Iterator[None]:
    """Run the tests' tiny tensor ops on one thread.

    Two OpenMP threads spin-waiting on a busy 2-core machine ran tiny training steps about 50x slower.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def shared_path(*parts: str) -> Path:
    """Return a path under ../shared/data, skipping the calling test (with the reason) if it is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real sample data not found at {path} (../shared/data beside the project root)")
    return path


@pytest.fixture
def shared_data() -> Path:
    """The ../shared/data folder; the test is skipped, saying why, where it is absent."""
    return shared_path()


@pytest.fixture
def compose_cfg(tmp_path: Path) -> Iterator[Callable[..., DictConfig]]:
    """Return ``f(overrides) -> cfg``: the real config composed through Hydra, with paths in ``tmp_path``.

    ``paths.output_dir``, ``paths.data_dir`` and ``paths.log_dir`` point into ``tmp_path`` unless the
    overrides set them; ``choices`` holds Hydra's runtime choices, as under ``python -m fcndepth``.
    """
    GlobalHydra.instance().clear()
    initialize_config_module(config_module="fcndepth.conf", version_base="1.3")

    def _compose(overrides: list[str] | None = None) -> DictConfig:
        overrides = list(overrides or [])
        cfg = compose_run(overrides)
        with open_dict(cfg):
            keys = {o.split("=", 1)[0].lstrip("+") for o in overrides}
            if "paths.output_dir" not in keys:
                cfg.paths.output_dir = str(tmp_path / "run")
            if "paths.data_dir" not in keys:
                cfg.paths.data_dir = str(tmp_path / "data")
            if "paths.log_dir" not in keys:
                cfg.paths.log_dir = str(tmp_path / "logs")
        return cfg

    yield _compose
    GlobalHydra.instance().clear()
