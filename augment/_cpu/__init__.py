"""The corruptions' CPU-only fast engines, each behind one eligibility predicate (private).

Every public op in :mod:`fcndepth.augment` checks its input once, then asks ``if _cpu_eligible(x, ...)`` and, if
so, returns the engine's result here; otherwise it runs its plain torch / kornia code, which is also the path of
autograd, of other devices (CUDA) and of the dtypes the engines do not take. The engines give the plain path's
result (bit for bit, or within the tolerances tests/augment asserts); they only make a CPU batch that records no
gradient cheaper. They assume the op has checked the shape, dtype and parameters; where the [0, 1] range check
of the input rides in the engine's own pass over the data, the docstring says so.

- :mod:`.planes`: OpenCV's direct filters on each image plane (motion and defocus blur, the exact Gaussian blur
  below ``OPENCV_EXACT_BELOW_PX``); predicate :func:`.planes.eligible`.
- :mod:`.fused`: one output buffer written image by image in place, each image range-checked just before its
  steps (pointwise, noise, weather ops); predicate :func:`.fused.eligible`.
- :mod:`.blur`, :mod:`.photometric`, :mod:`.noise`, :mod:`.digital`, :mod:`.weather`: each op's engine on the
  two above (and libjpeg, OpenCV's HLS conversions, direct streak drawing), with the op-specific predicates.
- :mod:`.poisson`: Poisson draws in independently seeded chunks.
- :func:`small_convolutions` (here): not an engine but the one setting a plain path runs under on the CPU,
  oneDNN off around kornia's tiny convolutions in the fog's plasma field.

Per-image and per-plane work runs in the shared thread pool (:func:`fcndepth.speed.threads.thread_map`). What
each engine measured against the plain path is in docs/performance.md ("Where the CPU speed code lives").
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def small_convolutions(device: torch.device) -> Iterator[None]:
    """Run the body with oneDNN off when ``device`` is the CPU (elsewhere: as it is); restore the setting after.

    kornia grows the fog's plasma fractal with single-channel 3×3 convolutions, for which oneDNN's set-up
    dominates on the CPU, where torch's own convolution gives the same field (to 1e-6, tested in
    tests/augment/test_weather.py) 3-4 times as fast
    (docs/performance.md). The switch is process-wide for as long as the body runs.
    ``torch.backends.mkldnn.flags`` is not used: it also resets the TF32 setting, which warns on every call.
    """
    if torch.device(device).type != "cpu":
        yield
        return
    onednn = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = onednn
