"""fcndepth.options: the config groups' options listed and loaded from the installed conf folder."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from fcndepth.errors import ConfigError
from fcndepth.options import chosen, load, options, record_choices

CONF = Path(__file__).resolve().parents[1] / "conf"


@pytest.mark.parametrize("group", ["model", "flow", "task", "corruption", "loss", "metrics"])
def test_options_are_the_yaml_files_of_the_source_tree(group: str) -> None:
    assert options(group) == sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_load_as_written_keeps_interpolations() -> None:
    node = load("loss", "log_rmse")
    assert node._target_ == "fcndepth.losses.LogRMSELoss"
    assert OmegaConf.to_container(node, resolve=False)["max_depth_m"] == "${model.max_depth_m}"


def test_load_into_a_config_resolves_against_the_runs_values() -> None:
    run = OmegaConf.create({"model": {"min_depth_m": 0.25, "max_depth_m": 80.0}, "loss": {"_target_": "x"}})
    node = load("loss", "si_log", run)
    assert (node.min_depth_m, node.max_depth_m, node.lambda_) == (0.25, 80.0, 0.5)
    assert run.loss._target_ == "x"  # the run's own config is left as it was


def test_load_drops_the_defaults_list_only_when_composing() -> None:
    assert "defaults" in load("task", "train_eval")
    assert "defaults" not in load("task", "train_eval", {"paths": {}})


def test_errors_name_the_group_and_the_options() -> None:
    with pytest.raises(ConfigError, match=r"model: unknown option 'nope' \(no conf/model/nope.yaml\); known: .*fcn"):
        load("model", "nope")
    with pytest.raises(ConfigError, match="config group 'nogroup': no folder conf/nogroup"):
        options("nogroup")
    with pytest.raises(ConfigError, match="conf/loss/si_log.yaml: does not resolve in this config"):
        load("loss", "si_log", {"data": {}})


def test_record_choices_leaves_hydras_groups_out() -> None:
    cfg = OmegaConf.create({})
    record_choices(cfg, {"model": "fcn_image", "hydra/launcher": "basic", "hydra": None, "experiment": None})
    assert OmegaConf.to_container(cfg.choices) == {"model": "fcn_image"}
    assert chosen(cfg, "model") == "fcn_image"
