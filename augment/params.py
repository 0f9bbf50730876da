"""Checks and coercion of corruption parameters (config values, floats or per-sample tensors)."""

from __future__ import annotations

import math

import torch

from fcndepth.device import thread_map
from fcndepth.errors import ConfigError


def check_range(
    value: float,
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> float:
    """Return ``value`` as a float after checking ``low <= value <= high`` (``low < value`` if ``low_open``).

    Raises:
        ConfigError: if ``value`` is not a finite number in the range; the message names the parameter.
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a number, got {value!r}") from exc
    bad_low = v <= low if low_open else v < low
    if math.isnan(v) or bad_low or v > high:
        bracket = "(" if low_open else "["
        raise ConfigError(f"{name}: expected a value in {bracket}{low:g}, {high:g}], got {value!r}")
    return v


def per_sample(
    value: float | torch.Tensor,
    batch: int,
    like: torch.Tensor,
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
) -> torch.Tensor:
    """Return ``value`` (a float or a (B,) tensor) as a (B, 1, 1, 1) tensor of ``like``'s dtype and device.

    Raises:
        ConfigError: if a tensor has another length than ``batch`` or a value lies outside ``[low, high]``.
    """
    if isinstance(value, torch.Tensor) and value.dim() > 0:
        if value.shape != (batch,):
            raise ConfigError(f"{name}: expected a float or a ({batch},) tensor, got shape {tuple(value.shape)}")
        v = value.to(device=like.device, dtype=like.dtype)
        if v.numel() and not bool(((v >= low) & (v <= high)).all()):
            raise ConfigError(f"{name}: expected values in [{low:g}, {high:g}], got {value.tolist()}")
        return v.view(batch, 1, 1, 1)
    v = check_range(float(value), name, low, high)
    return torch.full((batch, 1, 1, 1), v, dtype=like.dtype, device=like.device)


def as_pair(values: object, name: str) -> tuple[float, float]:
    """Return a YAML list / tuple of two numbers as a ``(low, high)`` tuple with ``low <= high``."""
    try:
        low, high = (float(v) for v in values)  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected [low, high], got {values!r}") from exc
    if low > high:
        raise ConfigError(f"{name}: expected low <= high, got [{low:g}, {high:g}]")
    return low, high


def uniform(
    low: float, high: float, batch: int, like: torch.Tensor, generator: torch.Generator | None
) -> torch.Tensor:
    """Return (B,) draws from U(low, high) from ``generator``, on ``like``'s device and dtype."""
    u = torch.rand(batch, generator=generator, device=_gen_device(generator, like), dtype=like.dtype)
    return (low + (high - low) * u).to(like.device)


def _gen_device(generator: torch.Generator | None, like: torch.Tensor) -> torch.device:
    # Draw on the generator's device (a CPU generator may drive a CUDA batch), then move.
    return generator.device if generator is not None else like.device


def randn(shape: tuple[int, ...], like: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Return N(0, 1) draws of ``shape`` from ``generator`` (on its device), moved to ``like``'s device and dtype."""
    dev = _gen_device(generator, like)
    return torch.randn(shape, generator=generator, device=dev, dtype=like.dtype).to(like.device)


#: Values per independently seeded chunk of :func:`poisson` draws on the CPU.
POISSON_CHUNK = 1 << 17


def poisson(rate: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Return Poisson draws with mean ``rate`` from ``generator`` (drawn on its device, returned on ``rate``'s).

    On the CPU, ``torch.poisson`` draws one value at a time on one thread (about 50 ns each: 250 ms for four
    375x1242 frames). There the flattened rates are cut into chunks of :data:`POISSON_CHUNK` values, each drawn
    from its own generator seeded by a draw from ``generator``, and the chunks run in the shared thread pool
    (:func:`fcndepth.device.thread_map`; 140 ms for the same frames on 2 cores). The chunks and their seeds do not
    depend on the number of threads, so a seed gives the same draws everywhere.
    """
    dev = _gen_device(generator, rate)
    lam = rate.detach().to(dev)
    if dev.type != "cpu" or lam.numel() <= POISSON_CHUNK:
        return torch.poisson(lam, generator=generator).to(device=rate.device, dtype=rate.dtype)
    flat = lam.contiguous().view(-1)
    out = torch.empty_like(flat)
    n_chunks = -(-flat.numel() // POISSON_CHUNK)
    seeds = torch.randint(0, 2**62, (n_chunks,), generator=generator).tolist()

    def draw(i: int) -> None:
        part = slice(i * POISSON_CHUNK, (i + 1) * POISSON_CHUNK)
        out[part] = torch.poisson(flat[part], generator=torch.Generator().manual_seed(seeds[i]))

    thread_map(draw, n_chunks)
    return out.view(lam.shape).to(device=rate.device, dtype=rate.dtype)
