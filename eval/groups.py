"""Metrics of subsets of an evaluation (car and drone sequences of the virtual city) from its per-image records."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any


def group_means(
    records: Iterable[Mapping[str, Any]],
    group_of: Callable[[str], str | None],
    names: Sequence[str],
) -> dict[str, dict[str, float]]:
    """Return ``{group: {metric: mean over that group's images}}`` from per-image records.

    Only images with counted pixels (``n_pixels > 0``) count, as in the evaluator's per-image mean; NaN
    values (a metric undefined on an image) are left out of their metric's mean, which is NaN where no
    image of the group has it. ``group_of(record["name"])`` names the group (None: in no group). Groups come
    in order of first appearance.

    Example:
        >>> recs = [{"name": "a1", "n_pixels": 5, "x": 1.0}, {"name": "b1", "n_pixels": 5, "x": 3.0},
        ...         {"name": "a2", "n_pixels": 5, "x": 2.0}, {"name": "a3", "n_pixels": 0, "x": 9.0}]
        >>> group_means(recs, lambda n: n[0], ["x"])
        {'a': {'x': 1.5}, 'b': {'x': 3.0}}
    """
    sums: dict[str, dict[str, list[float]]] = {}
    for rec in records:
        group = group_of(str(rec["name"]))
        if group is None or int(rec.get("n_pixels", 1)) <= 0:
            continue
        per = sums.setdefault(group, {k: [] for k in names})
        for k in names:
            v = float(rec[k])
            if not math.isnan(v):
                per[k].append(v)
    return {g: {k: (sum(v) / len(v) if v else math.nan) for k, v in per.items()} for g, per in sums.items()}
