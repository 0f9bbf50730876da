"""Flow on rendered virtual-city pairs: the sign/grid convention against the renderer's exact flow, and every flow
yaml composed through Hydra (the tasks that read the configured data: tests/tasks/test_flow_eval.py and
tests/tasks/test_flow_cache.py)."""

from __future__ import annotations

import pytest
from hydra.utils import instantiate
from torch.utils.data import default_collate

from fcndepth.augment.warp import backward_warp, photometric_error
from fcndepth.flow.base import check_source_for
from fcndepth.flow.registry import build_backend, known_backends

TINY = ["data=virtual_city_tiny", "data.sequences={test: 1}"]


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    """One folder for the module, so the tiny set renders once (prepare() is idempotent)."""
    return tmp_path_factory.mktemp("vc_data")


@pytest.fixture
def tiny_cfg(compose_cfg, data_dir):
    return lambda extra=(): compose_cfg([*TINY, f"paths.data_dir={data_dir}", *extra])


def pairs(cfg):
    source = instantiate(cfg.data)
    dataset = source.dataset("test")
    return source, default_collate([dataset[i] for i in range(len(dataset)) if dataset[i]["has_prev"]])


@pytest.mark.slow
def test_every_backend_lowers_photometric_error(tiny_cfg):
    cfg = tiny_cfg()
    source, batch = pairs(cfg)
    valid = batch["flow_valid"]
    err_zero = photometric_error(batch["image_t"], batch["image_prev"], valid).mean()
    epe_zero = batch["flow_gt"].norm(dim=1, keepdim=True)[valid].mean()
    assert epe_zero > 1.0, "the test needs pairs with real motion"
    for name in known_backends():
        if name == "zero":
            continue
        backend = build_backend(name, cfg)
        check_source_for(backend, source.provides, source.describe())
        flow = backend(batch["image_t"], batch["image_prev"], batch)
        err = photometric_error(batch["image_t"], backward_warp(batch["image_prev"], flow), valid).mean()
        epe = (flow - batch["flow_gt"]).norm(dim=1, keepdim=True)[valid].mean()
        assert err < 0.75 * err_zero, f"{name}: photometric error {err:.4f} vs zero flow {err_zero:.4f}"
        assert epe < 0.8 * epe_zero, f"{name}: EPE {epe:.2f} px vs zero flow {epe_zero:.2f} px"


def test_every_flow_yaml_composes(compose_cfg):
    for name in known_backends():
        cfg = compose_cfg([f"flow={name}"])
        backend = instantiate(cfg.flow)
        assert backend.config_key() == build_backend(name, cfg).config_key()
