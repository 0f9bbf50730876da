"""Inference backends: each turns a model and an example input into a fast callable, or says why it cannot.

``prepare_backend(name, model, example, threads)`` returns a :class:`Runner` (``runner(x) -> depth`` as fp32,
contiguous, on the CPU) or a :class:`Skipped` with the reason. A backend that is missing or fails on this
machine (no bf16 unit, no C++ compiler for ``torch.compile``, an op ONNX cannot express) is skipped with its
reason, never a crash: preparation includes one trial call on the example, inside the same guard.

Backends never modify the model they are given (they work on a deep copy).
"""

from __future__ import annotations

import copy
import importlib.util
import shutil
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from fcndepth.device import cpu_has_fast_bf16
from fcndepth.errors import ConfigError
from fcndepth.speed.relu import swap_relu


@dataclass(frozen=True)
class Skipped:
    """A backend that cannot run here, with the reason (shown in the benchmark table)."""

    reason: str


@dataclass(frozen=True)
class Runner:
    """A prepared backend: ``runner(x)`` returns the model output as a contiguous fp32 tensor."""

    name: str
    precision: str
    fn: Callable[[torch.Tensor], torch.Tensor]
    # Converts an fp32 NCHW input once, outside the timed call (memory format, dtype), as a robot's
    # runtime would keep its buffers in the backend's layout.
    convert_input: Callable[[torch.Tensor], torch.Tensor]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Return the output for an already converted input (see :attr:`convert_input`)."""
        return self.fn(x)

    def run(self, x: torch.Tensor) -> torch.Tensor:
        """Return the fp32 output for a plain fp32 NCHW input (conversion included)."""
        with torch.inference_mode():
            return self.fn(self.convert_input(x)).float().contiguous()


class _UnavailableError(Exception):
    """Raised inside a backend's preparation when a requirement is missing on this machine."""


def _identity(x: torch.Tensor) -> torch.Tensor:
    return x


def _channels_last(x: torch.Tensor) -> torch.Tensor:
    return x.contiguous(memory_format=torch.channels_last)


def _channels_last_bf16(x: torch.Tensor) -> torch.Tensor:
    return x.to(torch.bfloat16).contiguous(memory_format=torch.channels_last)


def _eval_copy(model: nn.Module) -> nn.Module:
    return copy.deepcopy(model).eval().requires_grad_(False)


def _bf16_eval_copy(model: nn.Module) -> nn.Module:
    # Eager and compiled bf16 run the bf16 ReLU that prepare_model gives inference (fcndepth.speed.relu);
    # traced backends record torch's ReLU whatever the module.
    return swap_relu(_eval_copy(model))


def _eager_fp32(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    m = _eval_copy(model)
    return Runner("eager_fp32", "fp32", lambda x: m(x), _identity)


def _channels_last_fp32(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    m = _eval_copy(model).to(memory_format=torch.channels_last)
    return Runner("channels_last_fp32", "fp32", lambda x: m(x), _channels_last)


def _need_bf16() -> None:
    if not cpu_has_fast_bf16():
        raise _UnavailableError("this CPU has no native bf16 (AVX-512 bf16 / AMX) according to oneDNN")


def _bf16_channels_last(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    # Weights and activations stored in bf16: half the memory traffic of autocast, which keeps fp32 weights
    # and casts them on every call.
    _need_bf16()
    m = _bf16_eval_copy(model).to(torch.bfloat16).to(memory_format=torch.channels_last)
    return Runner("bf16_channels_last", "bf16", lambda x: m(x), _channels_last_bf16)


def _bf16_autocast_channels_last(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    _need_bf16()
    m = _bf16_eval_copy(model).to(memory_format=torch.channels_last)

    def fn(x: torch.Tensor) -> torch.Tensor:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return m(x)

    return Runner("bf16_autocast_channels_last", "bf16", fn, _channels_last)


def _trace_frozen(m: nn.Module, example: torch.Tensor) -> torch.jit.ScriptModule:
    # TorchScript is deprecated in torch 2.13 but still the format many C++ runtimes load; keep the table
    # free of its deprecation warnings.
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        traced = torch.jit.trace(m, example, check_trace=False)
        return torch.jit.optimize_for_inference(torch.jit.freeze(traced))


def _torchscript_frozen(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    ts = _trace_frozen(_eval_copy(model), example)
    return Runner("torchscript_frozen", "fp32", lambda x: ts(x), _identity)


def _torchscript_frozen_bf16(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    _need_bf16()
    ts = _trace_frozen(_eval_copy(model).to(torch.bfloat16), _channels_last_bf16(example))
    return Runner("torchscript_frozen_bf16", "bf16", lambda x: ts(x), _channels_last_bf16)


def _onnxruntime_fp32(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    if importlib.util.find_spec("onnxruntime") is None:
        raise _UnavailableError("onnxruntime is not installed (pip install '.[export]')")
    from fcndepth.speed.export import export_onnx, onnx_session

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.onnx"
        export_onnx(_eval_copy(model), example, path, dynamic_hw=False)
        session = onnx_session(path, threads)
    input_name = session.get_inputs()[0].name

    def fn(x: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(session.run(None, {input_name: x.numpy()})[0])

    return Runner("onnxruntime_fp32", "fp32", fn, _identity)


def _compiled(model: nn.Module, bf16: bool) -> Callable[[torch.Tensor], torch.Tensor]:
    if shutil.which("g++") is None and shutil.which("c++") is None:
        raise _UnavailableError("torch.compile (inductor) needs a C++ compiler; none found on PATH")
    m = _bf16_eval_copy(model).to(torch.bfloat16) if bf16 else _eval_copy(model)
    m = m.to(memory_format=torch.channels_last)
    return torch.compile(m, dynamic=False)


def _torch_compile_fp32(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    return Runner("torch_compile_fp32", "fp32", _compiled(model, bf16=False), _channels_last)


def _torch_compile_bf16(model: nn.Module, example: torch.Tensor, threads: int) -> Runner:
    _need_bf16()
    return Runner("torch_compile_bf16", "bf16", _compiled(model, bf16=True), _channels_last_bf16)


BACKENDS: dict[str, Callable[[nn.Module, torch.Tensor, int], Runner]] = {
    "eager_fp32": _eager_fp32,
    "channels_last_fp32": _channels_last_fp32,
    "bf16_channels_last": _bf16_channels_last,
    "bf16_autocast_channels_last": _bf16_autocast_channels_last,
    "torchscript_frozen": _torchscript_frozen,
    "torchscript_frozen_bf16": _torchscript_frozen_bf16,
    "onnxruntime_fp32": _onnxruntime_fp32,
    "torch_compile_fp32": _torch_compile_fp32,
    "torch_compile_bf16": _torch_compile_bf16,
}

# Precision of each backend, known before preparing it (for the table when a backend is skipped).
PRECISIONS = {name: ("bf16" if "bf16" in name else "fp32") for name in BACKENDS}


# Largest max relative difference to eager fp32 on a probe input that a backend may show and still run.
# Loose on purpose (drift is measured and reported separately): it catches exports that are wrong, not
# imprecise, e.g. a tracer that baked a value computed outside torch into a constant.
PROBE_RTOL = {"fp32": 1e-3, "bf16": 0.25}


def _check_against_eager(runner: Runner, model: nn.Module, example: torch.Tensor) -> None:
    from fcndepth.speed.export import max_rel_diff

    probe = torch.rand(example.shape, generator=torch.Generator().manual_seed(12345), dtype=example.dtype)
    with torch.inference_mode():
        reference = model.eval()(probe).float()
    diff = max_rel_diff(runner.run(probe), reference)
    if not diff <= PROBE_RTOL[runner.precision]:
        raise _UnavailableError(
            f"output differs from eager fp32 on a probe input (max rel diff {diff:.3g} > "
            f"{PROBE_RTOL[runner.precision]:g}): the backend does not reproduce this model"
        )


def known_backends() -> list[str]:
    """Return the backend names in table order."""
    return list(BACKENDS)


def prepare_backend(name: str, model: nn.Module, example: torch.Tensor, threads: int = 2) -> Runner | Skipped:
    """Return a :class:`Runner` for backend ``name``, or :class:`Skipped` with the reason it cannot run here.

    Args:
        name: one of :func:`known_backends`.
        model: the module; it is deep-copied, never modified.
        example: an fp32 (1, C, H, W) input at the resolution to run (traced and compiled backends
            specialise to its shape).
        threads: intra-op threads for backends with their own thread pool (ONNX Runtime).

    Raises:
        ConfigError: on an unknown backend name (a typo in the config is not "unavailable").
    """
    if name not in BACKENDS:
        raise ConfigError(f"benchmark.backends: unknown backend {name!r}; known: {', '.join(BACKENDS)}")
    try:
        runner = BACKENDS[name](model, example, threads)
        # The trial call: lazy backends (torch.compile, ONNX Runtime) fail here rather than in the timing.
        runner.run(example)
        _check_against_eager(runner, model, example)
    except _UnavailableError as exc:
        return Skipped(str(exc))
    except Exception as exc:  # any failure of an optional backend is reported, not raised
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return Skipped(f"{type(exc).__name__}: {first_line[:200]}")
    return runner
