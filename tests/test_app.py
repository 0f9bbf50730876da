"""The Hydra app: every yaml of conf/ composes and instantiates; --help, unknown tasks, misspelt keys, run folders."""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import pytest
import yaml
from hydra.errors import ConfigCompositionException, InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from fcndepth.errors import ConfigError
from fcndepth.tasks import known_tasks, run_task

CONF = Path(str(files("fcndepth.conf")))
GROUPS = sorted(d.name for d in CONF.iterdir() if d.is_dir() and not d.name.startswith(("_", ".")))
IN_DEFAULTS = {next(iter(e)) for e in yaml.safe_load((CONF / "config.yaml").read_text())["defaults"]
               if isinstance(e, dict)}
CASES = [(g, f.stem) for g in GROUPS for f in sorted((CONF / g).glob("*.yaml"))]
# Nodes of the root config that Hydra builds (a ``_target_`` each); what every experiment must instantiate.
BUILT = ("data", "model", "flow", "loss", "trainer", "metrics", "augment", "flow_input")


def _override(group: str, name: str) -> str:
    return f"{group}={name}" if group in IN_DEFAULTS else f"+{group}={name}"


def _instantiate_node(cfg: DictConfig, key: str, tmp_path: Path | None = None):
    node = OmegaConf.select(cfg, key)
    assert isinstance(node, DictConfig), f"{key} is not a config node"
    # Mandatory values (``???``, e.g. a folder the user must name) get a placeholder folder.
    for field in [k for k in node if OmegaConf.is_missing(node, k)]:
        assert tmp_path is not None, f"{key}.{field} is mandatory"
        node[field] = str(tmp_path / field)
    return instantiate(node) if "_target_" in node else None


def test_the_groups_are_all_there():
    for group in ("task", "data", "model", "flow", "loss", "trainer", "paths", "metrics", "augment",
                  "corruption", "experiment"):
        assert group in GROUPS, group
    assert "experiment" not in IN_DEFAULTS  # so that +experiment=NAME works


@pytest.mark.parametrize(("group", "name"), CASES, ids=[f"{g}/{n}" for g, n in CASES])
def test_every_yaml_composes_and_instantiates(compose_cfg, group, name, tmp_path):
    if group == "hydra":
        cfg = compose_cfg([])  # the hydra group is composed into every config; nothing to build
        assert cfg.task.name in known_tasks()
        return
    cfg = compose_cfg([_override(group, name)])
    if group == "corruption":
        from fcndepth.augment.registry import build_corruption

        spec = yaml.safe_load((CONF / group / f"{name}.yaml").read_text())
        corruption = build_corruption(name, severity=1 if spec.get("severities") else None)
        assert callable(corruption)
    elif group == "experiment":
        for key in BUILT:
            assert _instantiate_node(cfg, key, tmp_path) is not None, key
        assert cfg.task.name in known_tasks()
    elif group == "task":
        assert cfg.task.name == name and name in known_tasks()
    elif group == "paths":
        assert OmegaConf.select(cfg, "paths.data_dir")
    elif group == "real":
        # A real-frame set: a data source, its metrics protocol and reference rows (fcndepth/tasks/real_frames.py).
        cfg.real.data.root = str(tmp_path)
        assert _instantiate_node(cfg, "real.data", tmp_path) is not None
        assert _instantiate_node(cfg, "real.metrics", tmp_path) is not None
        assert list(cfg.real.references)
    else:
        built = _instantiate_node(cfg, group, tmp_path)
        assert built is not None, f"conf/{group}/{name}.yaml has no _target_"
    if group in ("model",):
        model = _instantiate_node(cfg, "model")
        assert model.inputs in ("image", "image+flow") and isinstance(model.trainable, bool)


def test_the_default_config_builds_the_main_job(compose_cfg):
    cfg = compose_cfg([])
    assert cfg.task.name == "train_eval"
    model = _instantiate_node(cfg, "model")
    assert model.inputs == "image+flow"
    trainer = _instantiate_node(cfg, "trainer")
    assert trainer.lr == pytest.approx(1e-3) and trainer.precision == "auto"
    assert trainer.lr_schedule == "step"  # lowered during training, as in the paper
    paper = _instantiate_node(compose_cfg(["trainer=paper"]), "trainer")
    assert paper.optimizer == "sgd" and paper.lr == pytest.approx(1e-3) and paper.momentum == pytest.approx(0.9)


def test_help_lists_every_group_and_its_options():
    out = subprocess.run([sys.executable, "-m", "fcndepth", "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    for group in GROUPS:
        if group == "hydra":
            continue
        options = sorted(f.stem for f in (CONF / group).glob("*.yaml"))
        line = next((ln for ln in out.stdout.splitlines() if ln.startswith(f"{group}: ")), None)
        assert line is not None, f"--help does not list the group {group}"
        assert line == f"{group}: " + ", ".join(options)


def test_unknown_task_lists_the_known_ones(compose_cfg):
    cfg = compose_cfg([])
    with open_dict(cfg):
        cfg.task.name = "trian"
    with pytest.raises(ConfigError, match="unknown task 'trian'; known tasks: .*train, train_eval"):
        run_task(cfg)


def test_unknown_task_on_the_command_line():
    out = subprocess.run([sys.executable, "-m", "fcndepth", "task=trian"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode != 0
    assert "trian" in out.stderr and "train_eval" in out.stderr


def test_a_misspelt_key_fails(compose_cfg):
    with pytest.raises(ConfigCompositionException, match="trainer.epochz"):
        compose_cfg(["trainer.epochz=3"])
    cfg = compose_cfg([])
    with open_dict(cfg):
        cfg.trainer.epochz = 3  # as a misspelt key inside a yaml would arrive
    with pytest.raises(InstantiationException, match="epochz"):
        instantiate(cfg.trainer)


def test_two_run_folders_started_in_the_same_second_differ(compose_cfg):
    from hydra import compose

    cfg = compose(config_name="config", return_hydra_config=True)
    assert "%f" in OmegaConf.to_container(cfg.hydra.run, resolve=False)["dir"]  # microseconds
    # Each job composes its own config and resolves ${now:...} once; do that 20 times in quick succession.
    dirs = [OmegaConf.to_container(cfg.copy().hydra.run, resolve=True)["dir"] for _ in range(20)]
    by_second: dict[str, list[str]] = {}
    for d in dirs:
        by_second.setdefault(d.rsplit("-", 1)[0], []).append(d)
    crowded = max(by_second.values(), key=len)
    assert len(crowded) >= 2  # at least two started in the same second
    assert len(set(crowded)) == len(crowded), crowded


@pytest.mark.parametrize(("group", "name"), [("model", "fcn_image"), ("model", "fcn_flow_small"), ("flow", "zero"),
                                             ("loss", "si_log")])
def test_chosen_option_is_hydras_runtime_choice(compose_cfg, group, name):
    from fcndepth.options import chosen

    cfg = compose_cfg([f"{group}={name}"])
    assert chosen(cfg, group) == name
    assert chosen(cfg, "task") == "train_eval" and "hydra" not in cfg.choices


def test_chosen_without_a_record_names_the_group(compose_cfg):
    from fcndepth.errors import ConfigError
    from fcndepth.options import chosen

    cfg = compose_cfg([])
    cfg.choices = {}
    with pytest.raises(ConfigError, match="choices.model: the config does not record"):
        chosen(cfg, "model")


def _cli(tmp_path: Path, *overrides: str, full_error: bool = False) -> subprocess.CompletedProcess:
    """Run ``python -m fcndepth`` with its folders in ``tmp_path``; HYDRA_FULL_ERROR set only when asked."""
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    if full_error:
        env["HYDRA_FULL_ERROR"] = "1"
    args = [sys.executable, "-m", "fcndepth", *overrides, f"paths.log_dir={tmp_path / 'logs'}",
            f"paths.data_dir={tmp_path / 'data'}"]
    return subprocess.run(args, capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)


class TestErrorPrinting:
    """Issue 16.10: a project error is one ``error:`` line and status 2; a bug keeps its traceback."""

    def test_missing_kitti_root_is_one_line_and_status_2(self, tmp_path):
        missing = tmp_path / "no_kitti_here"
        out = _cli(tmp_path, "task=prepare", "data=kitti_eigen", f"data.root={missing}")
        assert out.returncode == 2, out.stderr
        assert out.stderr.splitlines() == [f"error: data.root: KITTI raw folder {missing} does not exist"]

    @pytest.mark.slow
    def test_an_error_raised_inside_instantiate_is_one_line_too(self, tmp_path):
        # Hydra wraps a constructor's ConfigError in an InstantiationException; the line is the ConfigError's.
        out = _cli(tmp_path, "task=prepare", "data=virtual_city_tiny", "data.sequences.train=0")
        assert out.returncode == 2, out.stderr
        lines = out.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: sequences.train: every split needs at least 1 "
                                                       "sequence, got train=0"), out.stderr

    @pytest.mark.slow
    def test_hydra_full_error_shows_the_traceback(self, tmp_path):
        out = _cli(tmp_path, "task=prepare", "data=kitti_eigen", f"data.root={tmp_path / 'none'}", full_error=True)
        assert out.returncode == 1
        assert "Traceback (most recent call last)" in out.stderr and "in require_root" in out.stderr
        assert out.stderr.rstrip().splitlines()[-1].startswith("fcndepth.errors.DataError: data.root: KITTI raw")
        assert "error: " not in out.stderr.split("Traceback")[0]

    @pytest.mark.slow
    def test_a_bug_keeps_its_traceback(self, tmp_path):
        # A data node that builds a plain dict: prepare() then fails with an AttributeError, not a project error.
        out = _cli(tmp_path, "task=prepare", "data=kitti_eigen", "data._target_=builtins.dict")
        assert out.returncode == 1
        assert "Traceback (most recent call last)" in out.stderr and "prepare.py" in out.stderr
        assert "AttributeError: 'dict' object has no attribute 'prepare'" in out.stderr
        assert not any(line.startswith("error: ") for line in out.stderr.splitlines())

    @pytest.mark.slow
    def test_multirun_runs_every_job_and_prints_no_traceback(self, tmp_path):
        roots = [tmp_path / "a", tmp_path / "b"]
        out = _cli(tmp_path, "-m", "task=prepare", "data=kitti_eigen", f"data.root={roots[0]},{roots[1]}")
        assert out.returncode == 1  # Hydra's status for a sweep with a failed job
        assert "Traceback" not in out.stderr
        assert f"error: data.root: KITTI raw folder {roots[0]} does not exist" in out.stderr.splitlines()
        assert f"data.root={roots[1]}" in out.stdout  # the second job was launched after the first failed


def test_project_error_unwraps_instantiate_only():
    from fcndepth.errors import DataError, project_error

    cause = DataError("x.png: truncated")
    wrapped = InstantiationException("Error in call to target 'a.B'")
    wrapped.__cause__ = cause
    assert project_error(cause) is cause and project_error(wrapped) is cause
    bug = RuntimeError("a bug")
    bug.__cause__ = cause  # a bug raised while handling a project error stays a bug
    assert project_error(bug) is None and project_error(KeyError("k")) is None
