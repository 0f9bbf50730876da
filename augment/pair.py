"""``PairCorruption``: one corruption applied to both frames of a pair with the same sampled parameters.

A pair corruption is called ``c(image_t, image_prev, depth=None, generator=None) -> (image_t, image_prev)``
(docs/interfaces.md). Parameters that describe the scene or the optics (blur kernel, gamma, fog field, motion
direction) are sampled once per pair and shared by both frames; sensor noise is drawn independently for each
frame at the same strength, as a real camera would. The op runs once per frame (stacking the frames would
cost a copy of both). The value range is checked by the functional op itself. All randomness comes from ``generator``.

:class:`PairFunction` makes a corruption of a plain function ``fn(image, **params)``, so that a deterministic new
corruption is one function and one yaml (docs/interfaces.md, "A new corruption").
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from fcndepth.checks import check_shape
from fcndepth.errors import ConfigError, ShapeError


def _check_frame(x: torch.Tensor, name: str) -> None:
    # Shape and dtype here, with the frame's name; the value range is checked once, by the functional op.
    check_shape(x, ["B", 3, "H", "W"], name)
    if not x.is_floating_point():
        raise ShapeError(f"{name}: expected a float image in [0, 1], got dtype {x.dtype}")


class PairCorruption(nn.Module):
    """Base class: subclasses implement :meth:`sample` (shared parameters) and :meth:`apply` (the op)."""

    #: Whether the corruption needs a depth map (B, 1, H, W) in metres.
    needs_depth: bool = False

    def sample(self, batch: int, like: torch.Tensor, generator: torch.Generator | None) -> dict[str, Any]:
        """Return the parameters shared by both frames: floats or (B,) tensors. Default: none."""
        return {}

    def apply(
        self,
        images: torch.Tensor,
        params: dict[str, Any],
        depth: torch.Tensor | None,
        generator: torch.Generator | None,
    ) -> torch.Tensor:
        """Return one corrupted frame (B, 3, H, W) for the shared ``params`` (each (B,) or a float)."""
        raise NotImplementedError

    def forward(
        self,
        image_t: torch.Tensor,
        image_prev: torch.Tensor,
        depth: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the corrupted ``(image_t, image_prev)``, both (B, 3, H, W) float in [0, 1].

        Args:
            image_t: (B, 3, H, W) frame t, float in [0, 1].
            image_prev: (B, 3, H, W) frame t-1.
            depth: (B, 1, H, W) depth of frame t in metres; only corruptions with ``needs_depth`` read it (and use
                it for both frames: consecutive frames are close in depth).
            generator: source of every random draw; the same seed gives the same output.

        Raises:
            ShapeError: on a bad image, frames of different shapes, or a missing or mis-shaped depth where needed.
        """
        _check_frame(image_t, "image_t")
        _check_frame(image_prev, "image_prev")
        if image_prev.shape != image_t.shape:
            raise ShapeError(
                f"image_prev: expected the shape of image_t {tuple(image_t.shape)}, got {tuple(image_prev.shape)}"
            )
        b = image_t.shape[0]
        if self.needs_depth:
            if depth is None:
                raise ShapeError(
                    f"{type(self).__name__} needs a dense depth map (B, 1, H, W) in metres; the batch has none"
                )
            check_shape(depth, [b, 1, image_t.shape[-2], image_t.shape[-1]], "depth")
        params = self.sample(b, image_t, generator)
        return self.apply(image_t, params, depth, generator), self.apply(image_prev, params, depth, generator)

    def extra_repr(self) -> str:
        return ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_") and k != "training")


def _resolve(path: str | Callable[..., Any], name: str) -> Callable[..., Any]:
    if callable(path):
        return path
    module, _, attr = str(path).rpartition(".")
    try:
        found = getattr(importlib.import_module(module), attr) if module else None
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"{name}: cannot import {path!r} ({exc})") from exc
    if not callable(found):
        raise ConfigError(f"{name}: expected the dotted path of a function (module.function), got {path!r}")
    return found


class PairFunction(PairCorruption):
    """The corruption ``fn(image, **params)``, applied to both frames with the same ``params``.

    For deterministic ops of the frame alone; one that draws parameters per pair, noise per frame, or reads the
    depth subclasses :class:`PairCorruption` instead (``sample`` and ``apply``).

    Args:
        fn: the functional op, or its dotted path (``fcndepth.augment.photometric.gamma_correct``): called as
            ``fn(images (B, 3, H, W), **params) -> (B, 3, H, W)``; it checks its inputs and parameter values.
        reference: optional per-image CPU reference for ``task=bench_corruptions``, or its dotted path:
            ``reference(frame (H, W, 3) uint8, **params) -> (H, W, 3) uint8``. Without one, the benchmark's row
            says "no reference".
        **params: the parameters, passed by name to ``fn`` (and ``reference``); a yaml's fixed arguments and its
            severity level's.

    Raises:
        ConfigError: if ``fn`` or ``reference`` cannot be imported, or ``params`` are not parameters of ``fn``.

    Example:
        >>> squared = PairFunction("fcndepth.augment.photometric.gamma_correct", gamma=2.0)
        >>> image_t, image_prev = squared(torch.full((1, 3, 2, 2), 0.5), torch.full((1, 3, 2, 2), 0.5))
        >>> image_t[0, 0, 0, 0].item(), image_prev[0, 0, 0, 0].item()
        (0.25, 0.25)
    """

    def __init__(
        self, fn: str | Callable[..., torch.Tensor], reference: str | Callable[..., Any] | None = None, **params: Any
    ) -> None:
        super().__init__()
        self.fn = _resolve(fn, "fn")
        self.fn_name = getattr(self.fn, "__name__", type(self.fn).__name__)
        self.reference = None if reference is None else _resolve(reference, "reference")
        signature = inspect.signature(self.fn)
        try:  # the names now, so that a misspelt parameter fails at construction; the values are fn's to check
            signature.bind_partial(None, **params)
            signature.bind(None, **params)
        except TypeError as exc:
            takes = ", ".join(list(signature.parameters)[1:])
            raise ConfigError(f"{self.fn_name}: {exc} (it takes {takes}; given {', '.join(params) or 'none'})"
                              ) from exc
        self.params = dict(params)

    def apply(self, images: torch.Tensor, params: dict[str, Any], depth: Any, generator: Any) -> torch.Tensor:
        return self.fn(images, **self.params)

    def extra_repr(self) -> str:
        return ", ".join([f"fn={self.fn_name}", *(f"{k}={v!r}" for k, v in self.params.items())])
