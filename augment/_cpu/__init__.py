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

Per-image and per-plane work runs in the shared thread pool (:func:`fcndepth.speed.threads.thread_map`). What
each engine measured against the plain path is in docs/performance.md ("Where the CPU speed code lives").
"""
