"""Checks of corruption inputs, coercion of their parameters (config values, floats or per-sample tensors), draws."""

from __future__ import annotations

import math

import torch

from fcndepth.augment._cpu import poisson as _cpu
from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError


def check_layout(x: torch.Tensor, name: str = "image") -> None:
    """Raise ``check_image``'s errors for the shape (B, 3, H, W) and the dtype of ``x``, not for its values.

    The public ops check this at the top; the [0, 1] range is checked by the path that runs (a CPU engine in its
    own pass over the data, the plain path with ``check_image``).

    Raises:
        ShapeError: if ``x`` is not a (B, 3, H, W) tensor of a float dtype.
    """
    check_shape(x, ["B", 3, "H", "W"], name)
    if not x.is_floating_point():
        raise ShapeError(f"{name}: expected a float image in [0, 1], got dtype {x.dtype}")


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


def poisson(rate: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Return Poisson draws with mean ``rate`` from ``generator`` (drawn on its device, returned on ``rate``'s).

    On the CPU, more than :data:`fcndepth.augment._cpu.poisson.POISSON_CHUNK` rates are drawn in independently
    seeded chunks in the shared thread pool (:mod:`fcndepth.augment._cpu.poisson`); the same seed gives the same
    draws for any thread count.
    """
    dev = _gen_device(generator, rate)
    lam = rate.detach().to(dev)
    if _cpu.eligible(lam):
        return _cpu.poisson(lam, generator).to(device=rate.device, dtype=rate.dtype)
    return torch.poisson(lam, generator=generator).to(device=rate.device, dtype=rate.dtype)
