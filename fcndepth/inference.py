"""Depth prediction from a frame pair: flow (if the model takes it), input assembly, the forward pass.

Training, evaluation, robustness sweeps and the benchmark all go through :func:`model_input`, so that the
network sees exactly the same input everywhere: flow computed from the frames handed in (after any
corruption), normalised with the ``flow_input`` the model was trained with, concatenated on channels.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch

from fcndepth.checks import check_image, check_same_hw
from fcndepth.device import autocast
from fcndepth.errors import ConfigError
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.models.inputs import assemble_input
from fcndepth.speed.relu import swap_relu

FlowBackend = Callable[..., torch.Tensor]


def model_input(
    inputs: str,
    image_t: torch.Tensor,
    image_prev: torch.Tensor,
    flow_backend: FlowBackend | None,
    flow_norm: FlowNormalization,
    batch: Mapping[str, Any] | None = None,
) -> torch.Tensor:
    """Return the (B, C, H, W) network input for a model taking ``inputs`` (``image`` or ``image+flow``).

    For ``image+flow`` the flow is computed by ``flow_backend(image_t, image_prev, batch=batch)``.

    Raises:
        ConfigError: for an unknown input kind, or a flow model with no flow backend.
        ShapeError: when the frames are not (B, 3, H, W) in [0, 1] of the same size.
    """
    check_image(image_t, "image_t")
    check_image(image_prev, "image_prev")
    check_same_hw(image_t, image_prev, "image_t", "image_prev")
    flow = None
    if inputs == "image+flow":
        if flow_backend is None:
            raise ConfigError("model inputs 'image+flow' need a flow backend (cfg.flow), got None")
        flow = flow_backend(image_t, image_prev, batch=batch)
    return assemble_input(image_t, flow, inputs, flow_norm)


def batch_intrinsics(batch: Mapping[str, Any] | None, device: torch.device) -> torch.Tensor | None:
    """Return ``batch["K"]`` (B, 3, 3) float32 on ``device``, or None when the batch has none."""
    if batch is None or "K" not in batch:
        return None
    return batch["K"].to(device=device, dtype=torch.float32)


def apply_precision(model: torch.nn.Module, device: torch.device, precision: str) -> torch.nn.Module:
    """Return ``model`` (on ``device``) laid out for ``precision``: for bf16 channels_last, and the CPU's bf16 ReLU.

    The ReLU swap (:func:`fcndepth.speed.relu.swap_relu`) changes no weight and no state-dict key; it speeds up
    bf16 passes that record no gradient (inference, validation) and leaves training passes to ``nn.ReLU``'s
    code. The model is changed in place and returned, as ``model.to`` does.
    """
    if precision == "bf16":
        model = model.to(memory_format=torch.channels_last)
        if torch.device(device).type == "cpu":
            model = swap_relu(model)
    return model


def prepare_model(model: torch.nn.Module, device: torch.device, precision: str) -> torch.nn.Module:
    """Return ``model`` on ``device`` in eval mode, laid out for ``precision`` (:func:`apply_precision`)."""
    return apply_precision(model.to(device).eval(), device, precision)


def predict_depth(
    model: torch.nn.Module,
    image_t: torch.Tensor,
    image_prev: torch.Tensor,
    flow_backend: FlowBackend | None,
    flow_norm: FlowNormalization,
    batch: Mapping[str, Any] | None = None,
    precision: str = "fp32",
) -> torch.Tensor:
    """Return the predicted depth (B, 1, H, W) float32 metres for frames on the model's device.

    Runs without gradients. The flow is computed from the frames given (so sweeps that corrupt the frames
    get flow recomputed after corruption); ``batch`` supplies ``K`` (used by the ``ground_plane`` baseline)
    and, for ``flow=gt``, ``flow_gt``.

    Args:
        model: a depth model (``inputs``, ``forward(x, K=None)``), already on the frames' device.
        image_t: (B, 3, H, W) frame t, float in [0, 1].
        image_prev: (B, 3, H, W) frame t-1 (a copy of ``image_t`` where there is none).
        flow_backend: ``backend(image_t, image_prev, batch=None) -> (B, 2, H, W)``; may be None for image models.
        flow_norm: the flow normalisation the model was trained with (``meta["flow_input"]``).
        batch: the batch the frames came from, or None.
        precision: ``"fp32"`` or ``"bf16"`` (autocast; pair with :func:`prepare_model`).

    Returns:
        Depth in metres, positive, (B, 1, H, W) float32.

    Raises:
        ConfigError: on an unknown precision, an unknown input kind, or a flow model without a flow backend.
        ShapeError: on frames of the wrong shape or range.
    """
    if precision not in ("fp32", "bf16"):
        raise ConfigError(f"precision: expected fp32 or bf16 (resolve auto with choose_precision), got {precision!r}")
    with torch.no_grad():
        x = model_input(model.inputs, image_t, image_prev, flow_backend, flow_norm, batch)
        if precision == "bf16":
            x = x.contiguous(memory_format=torch.channels_last)
        with autocast(x.device, precision):
            depth = model(x, K=batch_intrinsics(batch, x.device))
    return depth.float().contiguous()
