"""Device and precision choice: CUDA where present, bf16 autocast where the CPU has AMX / AVX-512 bf16."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

from fcndepth.errors import ConfigError


def resolve_device(name: str = "auto") -> torch.device:
    """Return the torch device for a config value: ``auto`` (CUDA if available, else CPU), ``cpu``, ``cuda[:N]``."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except RuntimeError as exc:
        raise ConfigError(f"device: unknown device {name!r}; use auto, cpu or cuda[:N]") from exc
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: {name!r} requested but CUDA is not available on this machine")
    return dev


def cpu_has_fast_bf16() -> bool:
    """Return True when oneDNN reports native bf16 support on this CPU (AVX-512 bf16 or AMX)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def bf16_available(device: torch.device) -> bool:
    """Return True when bf16 autocast is fast on ``device`` (a CUDA GPU with bf16, or a CPU with AMX/AVX-512 bf16)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    return device.type == "cpu" and cpu_has_fast_bf16()


def choose_precision(requested: str, device: torch.device) -> str:
    """Return ``"bf16"`` or ``"fp32"`` for a config value ``auto`` / ``bf16`` / ``fp32``.

    ``auto`` picks bf16 where :func:`bf16_available`; an explicit ``bf16`` on a device without it raises.
    """
    if requested not in ("auto", "bf16", "fp32"):
        raise ConfigError(f"precision: expected auto, bf16 or fp32, got {requested!r}")
    if requested == "auto":
        return "bf16" if bf16_available(device) else "fp32"
    if requested == "bf16" and not bf16_available(device):
        raise ConfigError(f"precision: bf16 requested but {device} has no fast bf16 support; use fp32 or auto")
    return requested


@contextlib.contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """Context manager running the body under bf16 autocast when ``precision == "bf16"``, else plainly."""
    if precision == "bf16":
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            yield
    else:
        yield
