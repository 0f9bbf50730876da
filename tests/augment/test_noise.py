"""Noise ops: statistics against their distributions, determinism from a generator, independence per image.

The statistics are tested on every ``device`` (tests/augment/conftest.py), the generator on that device.
"""

from __future__ import annotations

import pytest
import torch

from fcndepth.augment._cpu.poisson import POISSON_CHUNK
from fcndepth.augment.noise import GaussianNoise, LowLight, ShotNoise, gaussian_noise, low_light, shot_noise
from fcndepth.augment.params import poisson
from fcndepth.errors import ConfigError


def _gen(seed: int = 0, device: torch.device | str = "cpu") -> torch.Generator:
    return torch.Generator(device=device).manual_seed(seed)


def test_gaussian_noise_std_and_mean(device):
    x = torch.full((2, 3, 64, 96), 0.5, device=device)
    out = gaussian_noise(x, 0.08, _gen(device=device))
    # 36,864 draws: the sample std is within 2 % of 0.08 (its standard error is 0.4 %).
    assert float((out - x).std()) == pytest.approx(0.08, rel=0.02)
    assert abs(float((out - x).mean())) < 0.002


@pytest.mark.parametrize("size", [(2, 3, 64, 96), (4, 3, 128, 160)])  # the second: chunked draws on the CPU
def test_shot_noise_poisson_moments(device, size):
    x = torch.full(size, 0.5, device=device)
    out = shot_noise(x, 12.0, _gen(device=device))
    counts = out * 12.0
    # Poisson(6): mean 6, variance 6; counts are integers.
    assert torch.allclose(counts, counts.round(), atol=1e-4)
    assert float(counts.mean()) == pytest.approx(6.0, rel=0.02)
    assert float(counts.var()) == pytest.approx(6.0, rel=0.05)


def test_low_light_mean_and_variance(device):
    x = torch.full((2, 3, 64, 96), 0.64, device=device)
    out = low_light(x, 0.5, 1.5, 200.0, 0.01, _gen(device=device))
    dark = 0.5 * 0.64**1.5  # 0.256
    assert float(out.mean()) == pytest.approx(dark, rel=0.01)
    # Poisson variance dark / photons plus read noise variance.
    assert float(out.var()) == pytest.approx(dark / 200 + 0.01**2, rel=0.05)


@pytest.mark.parametrize(
    "op", [lambda x, g: gaussian_noise(x, 0.1, g), lambda x, g: shot_noise(x, 10, g),
           lambda x, g: low_light(x, 0.5, 1.5, 50, 0.02, g)]
)
def test_determinism_and_independence(images, op):
    a = op(images, _gen(3))
    assert torch.equal(a, op(images, _gen(3)))
    assert not torch.equal(a, op(images, _gen(4)))
    twin = torch.cat([images[:1], images[:1]])
    out = op(twin, _gen(1))
    assert not torch.equal(out[0], out[1])


def test_modules_equal_functional(images):
    assert torch.equal(GaussianNoise(0.1)(images, _gen()), gaussian_noise(images, 0.1, _gen()))
    assert torch.equal(ShotNoise(10)(images, _gen()), shot_noise(images, 10, _gen()))
    assert torch.equal(LowLight(0.4, 1.5, 60, 0.01)(images, _gen()), low_light(images, 0.4, 1.5, 60, 0.01, _gen()))


def test_exceptions(images):
    with pytest.raises(ConfigError, match=r"sigma: expected a value in \[0, 1\], got -0.1"):
        gaussian_noise(images, -0.1)
    with pytest.raises(ConfigError, match=r"photons: expected a value in \[1e-06, inf\], got 0"):
        shot_noise(images, 0)


def test_chunked_poisson_draws_do_not_depend_on_the_thread_count():
    rate = torch.rand(3 * POISSON_CHUNK + 17) * 40
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = poisson(rate, _gen(5))
        torch.set_num_threads(2)
        two = poisson(rate, _gen(5))
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(one, two)
    assert not torch.equal(one, poisson(rate, _gen(6)))


def test_chunked_poisson_chunks_are_independent_draws():
    counts = poisson(torch.full((4 * POISSON_CHUNK,), 5.0), _gen(2)).view(4, POISSON_CHUNK)
    # Each chunk has its own stream: no two chunks repeat each other, and together they are Poisson(5).
    for i in range(4):
        for j in range(i + 1, 4):
            assert not torch.equal(counts[i], counts[j])
    assert torch.equal(counts, counts.round()) and bool((counts >= 0).all())
    assert float(counts.mean()) == pytest.approx(5.0, rel=0.005)
    assert float(counts.var()) == pytest.approx(5.0, rel=0.01)
    # Neighbouring chunks are uncorrelated.
    assert abs(float(torch.corrcoef(counts)[0, 1])) < 0.01
