"""Fixtures of the task tests, session-wide so that each is built once for every module that uses it: the tiny
virtual city rendered, and the sweep's default model trained."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from omegaconf import DictConfig

from tests.tasks.helpers import CITY, TINY
from tests.training_helpers import render_tiny_data


@pytest.fixture(scope="session")
def composer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Callable[..., DictConfig], Path]]:
    """Return ``compose(overrides, experiment, base) -> cfg`` on the tiny data, and the shared folder."""
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import open_dict

    from tests.hydra_helpers import compose_run

    root = tmp_path_factory.mktemp("sweep")
    runs = iter(range(1000))

    def _compose(overrides=(), experiment="blur_sweep", base=TINY):
        if not GlobalHydra.instance().is_initialized():
            initialize_config_module(config_module="fcndepth.conf", version_base="1.3")
        extra = [f"+experiment={experiment}"] if experiment else []
        cfg = compose_run([*extra, *base, *overrides])
        with open_dict(cfg):
            cfg.paths.data_dir = str(root / "data")
            cfg.paths.log_dir = str(root / "logs")
            cfg.paths.output_dir = str(root / "runs" / str(next(runs)))
        return cfg

    GlobalHydra.instance().clear()
    yield _compose, root
    GlobalHydra.instance().clear()


@pytest.fixture(scope="session")
def tiny(composer):
    """Return ``(compose, ckpt, root)`` with the default model of the tiny config trained once (1 epoch), cached."""
    from fcndepth.tasks.sweep import default_checkpoint

    compose, root = composer
    return compose, default_checkpoint(compose()), root


@pytest.fixture(scope="session")
def tiny_data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny virtual city, rendered once for the CLI runs (train_eval, train)."""
    return render_tiny_data(tmp_path_factory)


@pytest.fixture(scope="session")
def city_data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder for the session, so that the one-sequence city renders once (prepare() is idempotent)."""
    return tmp_path_factory.mktemp("vc_data")


@pytest.fixture
def city_cfg(compose_cfg, city_data_dir):
    """Return ``f(extra) -> cfg``: the real config on one test sequence of the tiny virtual city."""
    return lambda extra=(): compose_cfg([*CITY, f"paths.data_dir={city_data_dir}", *extra])
