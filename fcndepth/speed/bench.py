"""One benchmark cell: a model at one resolution on every backend → table rows (latency, fps, GFLOP/s, drift, δ).

Rows are plain dicts with the columns of :data:`COLUMNS`; a skipped backend gives a row whose ``status``
says why and whose numbers are empty. The fastest backend's runner is returned for the pipeline timing.
"""

from __future__ import annotations

import copy
import gc
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from fcndepth.errors import ConfigError
from fcndepth.speed.backends import PRECISIONS, Runner, Skipped, prepare_backend
from fcndepth.speed.export import max_rel_diff
from fcndepth.speed.flops import count_flops, count_params
from fcndepth.speed.timing import Timing, time_calls

COLUMNS = (
    "variant", "resolution", "backend", "precision", "weights", "params_M", "GFLOP", "latency_ms", "p90_ms",
    "min_ms", "fps", "GFLOP_per_s", "pct_fp32_peak", "pct_bf16_peak", "drift_max_rel", "delta1", "delta1_change",
    "status",
)

# δ<1.25 of a backend on the test split, given its runner (None when no checkpoint is benchmarked).
DeltaFn = Callable[[Runner], float]


@dataclass
class Variant:
    """A model to benchmark: its name, the module, its input kind and where its weights come from."""

    name: str
    model: nn.Module
    inputs: str
    weights: str
    delta_fn: DeltaFn | None = None
    delta_resolution: tuple[int, int] | None = None


def default_init(model: nn.Module) -> nn.Module:
    """Return a copy of ``model`` with every layer's weights re-drawn by PyTorch's default initialiser.

    Untrained FCNs start with a near-zero last layer (constant output), which would make the drift of a
    reduced-precision backend look artificially small; default-initialised weights give outputs that vary
    over the image, so the drift is measured on a network that computes something.
    """
    m = copy.deepcopy(model)
    gen_state = torch.random.get_rng_state()
    torch.manual_seed(0)
    for module in m.modules():
        if module is not m and hasattr(module, "reset_parameters"):
            module.reset_parameters()
    torch.random.set_rng_state(gen_state)
    return m


def benchmark_cell(
    variant: Variant,
    fixed_input: torch.Tensor,
    backends: Sequence[str],
    peaks: dict[str, float | None],
    runs: int,
    warmup: int,
    threads: int,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[dict[str, Any]], Runner | None]:
    """Return the table rows of ``variant`` at ``fixed_input``'s resolution, one per backend, and the fastest runner.

    Args:
        variant: the model and how its weights were obtained.
        fixed_input: the (1, C, H, W) fp32 input every backend is timed and compared on.
        backends: backend names (see :func:`fcndepth.speed.backends.known_backends`).
        peaks: ``{"fp32": GFLOP/s, "bf16": GFLOP/s or None}`` measured in this run.
        runs: timed calls per backend; warmup: untimed calls first.
        threads: intra-op threads (ONNX Runtime; PyTorch's are set process-wide by the caller).
        progress: called with each backend's name before it runs (progress bar text).
    """
    model = variant.model.eval()
    h, w = fixed_input.shape[-2:]
    with torch.inference_mode():
        reference = model(fixed_input).float()
    flops = count_flops(model, fixed_input)
    base = {
        "variant": variant.name, "resolution": f"{h}×{w}", "weights": variant.weights,
        "params_M": count_params(model) / 1e6, "GFLOP": flops / 1e9,
    }
    rows: list[dict[str, Any]] = []
    best: tuple[float, Runner] | None = None
    delta_here = variant.delta_fn is not None and variant.delta_resolution == (h, w)
    reference_delta = None
    for name in backends:
        if progress is not None:
            progress(f"{variant.name} {h}×{w} {name}")
        row = {**base, "backend": name, "precision": PRECISIONS[name]}
        timed = time_backend(name, model, fixed_input, runs, warmup, threads)
        if isinstance(timed, Skipped):
            rows.append({**row, "status": f"skipped: {timed.reason}"})
            continue
        runner, timing = timed
        gflops_per_s = flops / 1e9 / (timing.median_ms / 1000.0)
        row.update(
            latency_ms=timing.median_ms, p90_ms=timing.p90_ms, min_ms=timing.min_ms, fps=timing.fps,
            GFLOP_per_s=gflops_per_s,
            pct_fp32_peak=100.0 * gflops_per_s / peaks["fp32"],
            pct_bf16_peak=100.0 * gflops_per_s / peaks["bf16"] if peaks.get("bf16") else None,
            drift_max_rel=max_rel_diff(runner.run(fixed_input), reference), status="ok",
        )
        if delta_here:
            row["delta1"] = variant.delta_fn(runner)
            if name == "eager_fp32":
                reference_delta = row["delta1"]
        else:
            row["delta1"] = "no checkpoint" if variant.delta_fn is None else f"checkpoint at {variant.delta_resolution}"
        rows.append(row)
        if best is None or timing.median_ms < best[0]:
            best = (timing.median_ms, runner)
        del runner
        gc.collect()
    if reference_delta is not None:
        for row in rows:
            if isinstance(row.get("delta1"), float):
                row["delta1_change"] = row["delta1"] - reference_delta
    return rows, (best[1] if best else None)


def time_backend(name: str, model: nn.Module, example: torch.Tensor, runs: int, warmup: int,
                 threads: int) -> tuple[Runner, Timing] | Skipped:
    """Return backend ``name``'s runner and its latency on ``example`` (converted once, outside the timed
    calls), or :class:`Skipped` where the backend cannot run here."""
    runner = prepare_backend(name, model, example, threads)
    if isinstance(runner, Skipped):
        return runner
    x = runner.convert_input(example)
    return runner, time_calls(lambda: runner(x), runs=runs, warmup=warmup)


def best_latency(model: nn.Module, height: int, width: int, backends: Sequence[str], runs: int, warmup: int,
                 threads: int) -> dict[str, Any]:
    """Return the batch-1 latency of ``model`` at ``height`` × ``width`` on the fastest of ``backends``.

    The network alone, as in the benchmark's rows (input already in the backend's layout; no flow, no data
    loading). Returns ``{"latency_ms", "fps", "backend", "skipped"}``: the median of ``runs`` timed calls of the
    fastest backend that runs here, and ``{name: reason}`` for those that do not.

    Raises:
        ConfigError: on an unknown backend name or when none of ``backends`` runs here.
    """
    model = model.eval()
    example = torch.rand(1, int(model.in_channels), height, width, generator=torch.Generator().manual_seed(0))
    best: dict[str, Any] | None = None
    skipped: dict[str, str] = {}
    for name in backends:
        timed = time_backend(name, model, example, runs, warmup, threads)
        if isinstance(timed, Skipped):
            skipped[name] = timed.reason
            continue
        runner, timing = timed
        if best is None or timing.median_ms < best["latency_ms"]:
            best = {"latency_ms": timing.median_ms, "fps": timing.fps, "backend": name}
        del runner
        gc.collect()
    if best is None:
        raise ConfigError(f"latency: none of the backends {list(backends)} runs here: {skipped}")
    return {**best, "skipped": skipped}
