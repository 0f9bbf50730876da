"""``task=flow_cache`` on one sequence of the tiny virtual city (the fixture ``city_cfg`` of tests/tasks/conftest.py):
computed once, then reused; its config errors."""

from __future__ import annotations

import pytest

from fcndepth.errors import ConfigError
from fcndepth.tasks import run_task


@pytest.mark.slow
def test_flow_cache_task(city_cfg, tmp_path):
    cfg = city_cfg(["task=flow_cache", "flow=tvl1_cached", "flow.backend.num_warp=1", "flow.backend.num_iter=2",
                    "task.splits=[test]"])
    first = run_task(cfg)
    assert first["counts"]["test"] == {"pairs": 3, "computed": 3, "reused": 0}
    assert run_task(cfg)["counts"]["test"] == {"pairs": 3, "computed": 0, "reused": 3}
    with pytest.raises(ConfigError, match="needs a cached flow backend"):
        run_task(city_cfg(["task=flow_cache", "flow=dis"]))
    with pytest.raises(ConfigError, match=r"task.splits: \['dev'\] not in the data's splits"):
        run_task(city_cfg(["task=flow_cache", "flow=tvl1_cached", "task.splits=[dev]"]))
