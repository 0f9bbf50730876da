"""Real test images for the augment tests (64x96 crops of the KITTI frames in ../shared/data) and the devices
each op's reference test runs on.

Where the shared data is absent, crops of scikit-image's bundled photographs stand in, so these tests still run.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np
import pytest
import torch
from PIL import Image

from fcndepth.augment import blur, noise, photometric, weather
from fcndepth.augment._cpu import blur as cpu_blur
from fcndepth.augment._cpu import digital as cpu_digital
from fcndepth.augment._cpu import fused as cpu_fused
from fcndepth.augment._cpu import noise as cpu_noise
from fcndepth.augment._cpu import photometric as cpu_photometric
from fcndepth.augment._cpu import planes as cpu_planes
from fcndepth.augment._cpu import poisson as cpu_poisson
from fcndepth.augment._cpu import weather as cpu_weather
from tests.conftest import SHARED_DATA

CROP_H, CROP_W = 64, 96


def real_frames_uint8() -> list[np.ndarray]:
    """Return three (64, 96, 3) uint8 crops of real photographs (KITTI where present, else scikit-image)."""
    folder = SHARED_DATA / "kitti_object" / "image_2"
    names = ["000000.png", "000001.png", "000002.png"]
    if all((folder / n).exists() for n in names):
        frames = [np.asarray(Image.open(folder / n).convert("RGB")) for n in names]
        # A textured band across the road and cars, away from the sky.
        return [np.ascontiguousarray(f[150 : 150 + CROP_H, 400 : 400 + CROP_W]) for f in frames]
    from skimage import data

    return [np.ascontiguousarray(img()[100 : 100 + CROP_H, 100 : 100 + CROP_W, :3])
            for img in (data.astronaut, data.chelsea, data.coffee)]


def to_tensor(frames: list[np.ndarray], dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Return (N, 3, H, W) float in [0, 1] from (H, W, 3) uint8 arrays."""
    return torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2).to(dtype) / 255.0


def to_numpy(batch: torch.Tensor) -> np.ndarray:
    """Return (N, H, W, 3) float64 from a (N, 3, H, W) tensor."""
    return batch.detach().permute(0, 2, 3, 1).double().cpu().numpy()


@pytest.fixture(scope="session")
def frames_uint8() -> list[np.ndarray]:
    return real_frames_uint8()


@pytest.fixture(scope="session")
def images(frames_uint8: list[np.ndarray]) -> torch.Tensor:
    """(3, 3, 64, 96) float32 real image crops in [0, 1]."""
    return to_tensor(frames_uint8)


def _never(*args: object) -> bool:
    return False


def _engine_ran(name: str) -> Callable[..., None]:
    def ran(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"the CPU engine {name} ran on the forced plain path")

    return ran


def force_plain_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every CPU engine's predicate answer False, so that the ops run their plain torch / kornia path (the
    path a GPU takes) on the CPU; an engine that still ran would raise."""
    for module in (blur, noise, photometric, weather):
        monkeypatch.setattr(module, "_cpu_eligible", _never)
    for engine in (cpu_planes, cpu_fused, cpu_poisson):
        monkeypatch.setattr(engine, "eligible", _never)
    for area in (cpu_blur, cpu_digital, cpu_noise, cpu_photometric, cpu_weather):
        for name, fn in list(vars(area).items()):
            if inspect.isfunction(fn) and fn.__module__ == area.__name__ and not name.endswith("eligible"):
                monkeypatch.setattr(area, name, _engine_ran(f"{area.__name__}.{name}"))


@pytest.fixture(params=["cpu", "cpu-plain",
                        pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(),
                                                                      reason="no CUDA device"))])
def device(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> torch.device:
    """The device of an op's reference test: the CPU (its engines run where eligible), the CPU with every engine
    switched off (``cpu-plain``: the plain torch path, which is also the GPU path), and CUDA where there is one."""
    if request.param == "cpu-plain":
        force_plain_path(monkeypatch)
        return torch.device("cpu")
    return torch.device(request.param)
