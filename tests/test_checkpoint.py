"""Checkpoints: round trip through the file, atomic writes, safe loading, and clear errors for bad files."""

from __future__ import annotations

import errno
import importlib
import os
import re
from importlib.resources import files
from pathlib import Path
from typing import ClassVar

import pytest
import torch
from omegaconf import OmegaConf

from fcndepth.checkpoint import (
    allowed_targets,
    build_flow_from_meta,
    config_hash,
    load_checkpoint,
    load_model,
    save_checkpoint,
)
from fcndepth.errors import CheckpointError
from tests.training_helpers import SMALL_MODEL, H, PairDataset, W, make_trainer, meta, small_model

MODEL_DIR = files("fcndepth.conf") / "model"
FLOW_DIR = files("fcndepth.conf") / "flow"
MODEL_NAMES = sorted(p.name[: -len(".yaml")] for p in MODEL_DIR.iterdir() if p.name.endswith(".yaml"))
FLOW_NAMES = sorted(p.name[: -len(".yaml")] for p in FLOW_DIR.iterdir() if p.name.endswith(".yaml"))


def _state(model=None, **extra):
    model = model or small_model(1)
    return {"model": model.state_dict(), "model_config": dict(SMALL_MODEL), "meta": meta(), **extra}


class TestRoundTrip:
    def test_load_model_predicts_like_the_saved_model(self, tmp_path):
        model = small_model(1).eval()
        path = save_checkpoint(tmp_path / "c.pt", _state(model, epoch=3))
        loaded, info = load_model(path, "cpu")
        x = torch.rand(2, 5, H, W)
        torch.testing.assert_close(loaded(x), model(x), rtol=0, atol=0)
        assert not loaded.training
        assert info["inputs"] == "image+flow" and info["epoch"] == 3 and info["path"] == str(path)
        assert info["flow_input"] == {"scale_rel_width": 0.05, "clip": 1.0}

    def test_plain_values_survive(self, tmp_path):
        rng = {"python": (3, tuple(range(5)), None), "numpy": {"keys": torch.arange(4), "pos": 2}}
        path = save_checkpoint(tmp_path / "c.pt", _state(rng=rng, history={"steps": [{"step": 1, "loss": 0.5}]}))
        state = load_checkpoint(path)
        assert state["rng"]["python"] == (3, (0, 1, 2, 3, 4), None)
        assert state["history"]["steps"][0]["loss"] == 0.5

    def test_failed_write_keeps_the_previous_file(self, tmp_path, monkeypatch):
        path = save_checkpoint(tmp_path / "c.pt", _state(epoch=1))

        def broken_save(obj, f):
            f.write(b"half")
            raise OSError("device error")

        monkeypatch.setattr(torch, "save", broken_save)
        with pytest.raises(CheckpointError, match="cannot write checkpoint .*c.pt: device error; the previous c.pt "
                                                  "is unchanged"):
            save_checkpoint(path, _state(epoch=2))
        monkeypatch.undo()
        assert load_checkpoint(path)["epoch"] == 1
        assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]


def _full_disk_oserror(code):
    def save(obj, f):
        f.write(b"PK\x03\x04 part of the archive")
        raise OSError(code, os.strerror(code))

    return save


def _torch_on_a_full_disk(obj, f):
    # What torch 2.x raises writing to a Python file on a full file system (seen on a full tmpfs): its
    # "unexpected pos" error, raised while handling the file's OSError(ENOSPC).
    f.write(b"PK\x03\x04 part of the archive")
    try:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    except OSError:
        # Raised while handling, not "from" it, as torch's writer does.
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 704 vs 598")  # noqa: B904


def _dev_full(through_python_file):
    """Return a torch.save that writes to /dev/full, where every write fails with ENOSPC, as on a full disk."""
    real_save = torch.save

    def save(obj, f):
        f.write(b"PK\x03\x04 part of the archive")
        if through_python_file:
            with open("/dev/full", "wb") as full:
                real_save(obj, full)
        else:  # torch opens the file itself and sees only a short write
            real_save(obj, "/dev/full")

    return save


NO_SPACE = r"no space left on the device holding {folder} \(ENOSPC: No space left on device\)"
DEV_FULL = pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")


class TestFullDisk:
    """A full disk while saving is a CheckpointError naming the file and the lack of space (issue 16, defect 6)."""

    @pytest.mark.parametrize(("fake_save", "reason"), [
        pytest.param(_full_disk_oserror(errno.ENOSPC), NO_SPACE, id="ENOSPC"),
        pytest.param(_full_disk_oserror(errno.EDQUOT), r"no space left on the device holding {folder} "
                     r"\(EDQUOT: Disk quota exceeded\)", id="EDQUOT"),
        pytest.param(_torch_on_a_full_disk, NO_SPACE, id="torch_unexpected_pos_after_ENOSPC"),
        pytest.param(_dev_full(True), NO_SPACE, id="dev_full", marks=DEV_FULL),
        pytest.param(_dev_full(False), r"the writer failed \(.*\), as torch does when the disk is full; "
                     r"[\d,]+ bytes free in {folder}", id="dev_full_torch_writes", marks=DEV_FULL),
    ])
    def test_names_the_path_and_keeps_the_previous_file(self, tmp_path, monkeypatch, fake_save, reason):
        path = save_checkpoint(tmp_path / "last.pt", _state(epoch=1))
        before = path.read_bytes()
        monkeypatch.setattr(torch, "save", fake_save)
        message = rf"cannot write checkpoint {re.escape(str(path))}: {reason.format(folder=re.escape(str(tmp_path)))}"
        with pytest.raises(CheckpointError, match=message + "; the previous last.pt is unchanged$"):
            save_checkpoint(path, _state(epoch=2))
        assert path.read_bytes() == before
        assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]  # no temporary file left behind

    def test_a_first_save_leaves_no_file(self, tmp_path, monkeypatch):
        monkeypatch.setattr(torch, "save", _full_disk_oserror(errno.ENOSPC))
        with pytest.raises(CheckpointError, match=r"best.pt: no space left on the device .*No space left on device\)$"):
            save_checkpoint(tmp_path / "best.pt", _state())
        assert list(tmp_path.iterdir()) == []

    def test_the_trainer_reports_it_and_keeps_the_last_good_checkpoint(self, tmp_path, monkeypatch):
        make_trainer(tmp_path, epochs=1).fit(PairDataset(2))
        before = (tmp_path / "checkpoints" / "last.pt").read_bytes()
        monkeypatch.setattr(torch, "save", _full_disk_oserror(errno.ENOSPC))
        with pytest.raises(CheckpointError, match=r"cannot write checkpoint .*last.pt: no space left"):
            make_trainer(tmp_path, epochs=2, resume="auto").fit(PairDataset(2))
        monkeypatch.undo()
        assert (tmp_path / "checkpoints" / "last.pt").read_bytes() == before


class TestErrors:
    def test_missing(self, tmp_path):
        with pytest.raises(CheckpointError, match="checkpoint not found: .*missing.pt"):
            load_model(tmp_path / "missing.pt", "cpu")

    def test_truncated(self, tmp_path):
        path = save_checkpoint(tmp_path / "c.pt", _state())
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        with pytest.raises(CheckpointError, match="corrupt or unreadable checkpoint .*c.pt"):
            load_checkpoint(path)

    def test_not_ours(self, tmp_path):
        torch.save({"state_dict": {}}, tmp_path / "other.pt")
        with pytest.raises(CheckpointError, match="other.pt is not an fcndepth checkpoint"):
            load_checkpoint(tmp_path / "other.pt")

    def test_arbitrary_objects_are_refused(self, tmp_path):
        torch.save({"format": "fcndepth-checkpoint", "obj": OmegaConf.create({"a": 1})}, tmp_path / "evil.pt")
        with pytest.raises(CheckpointError, match="corrupt or unreadable checkpoint .*evil.pt"):
            load_checkpoint(tmp_path / "evil.pt")

    def test_meta_incomplete(self, tmp_path):
        state = _state()
        del state["meta"]["flow_input"]
        path = save_checkpoint(tmp_path / "c.pt", state)
        with pytest.raises(CheckpointError, match="meta lacks \\['flow_input'\\]"):
            load_checkpoint(path)

    def test_weights_of_another_model(self, tmp_path):
        state = _state()
        state["model_config"] = {**SMALL_MODEL, "widths": [8, 16, 16, 16, 64]}
        path = save_checkpoint(tmp_path / "c.pt", state)
        with pytest.raises(CheckpointError, match="c.pt: weights do not fit the model it names"):
            load_model(path, "cpu")

    def test_unbuildable_model(self, tmp_path):
        state = _state()
        state["model_config"] = {"_target_": "fcndepth.models.fcn.NoSuchNet"}
        path = save_checkpoint(tmp_path / "c.pt", state)
        with pytest.raises(CheckpointError, match="c.pt: cannot build its model"):
            load_model(path, "cpu")

    def test_inputs_disagree_with_meta(self, tmp_path):
        state = _state()
        state["meta"]["inputs"] = "image"
        path = save_checkpoint(tmp_path / "c.pt", state)
        with pytest.raises(CheckpointError, match="model takes inputs 'image\\+flow' but meta says 'image'"):
            load_model(path, "cpu")

    def test_save_needs_model_config_and_meta(self, tmp_path):
        with pytest.raises(CheckpointError, match="lacks \\['model_config', 'meta'\\]"):
            save_checkpoint(tmp_path / "c.pt", {"model": {}})


class _Payload:
    """Unpickling this opens (creates) ``marker`` for writing: the side effect a crafted torch.load would have."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


def crafted_configs(tmp_path: Path) -> dict[str, tuple[dict, Path]]:
    """Return ``{name: (model_config, file its side effect would create)}`` for targets a checkpoint may not name."""
    marker = tmp_path / "pwned"
    payload = tmp_path / "payload.pt"
    torch.save(_Payload(marker), payload)
    source = tmp_path / "secret.txt"
    source.write_text("secret")
    return {
        "numpy.savetxt": ({"_target_": "numpy.savetxt", "fname": str(marker), "X": [1.0, 2.0]}, marker),
        "torch.load": ({"_target_": "torch.load", "f": str(payload), "weights_only": False}, marker),
        "builtins.exec": ({"_target_": "builtins.exec", "_args_": [f"open({str(marker)!r}, 'w')"]}, marker),
        "os.system": ({"_target_": "os.system", "command": f"touch {marker}"}, marker),
        "subprocess.Popen": ({"_target_": "subprocess.Popen", "args": ["touch", str(marker)]}, marker),
        "shutil.copyfile": ({"_target_": "shutil.copyfile", "src": str(source), "dst": str(marker)}, marker),
    }


def _yaml(folder, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(str(folder / f"{name}.yaml")), resolve=False)


class TestSafeLoading:
    """A checkpoint names only the project's own model and flow classes (issue 16, defect 1)."""

    @pytest.mark.parametrize("target", ["numpy.savetxt", "torch.load", "builtins.exec", "os.system",
                                        "subprocess.Popen", "shutil.copyfile"])
    def test_a_foreign_model_target_is_refused_before_it_runs(self, tmp_path, target):
        config, marker = crafted_configs(tmp_path)[target]
        path = save_checkpoint(tmp_path / "evil.pt", {**_state(), "model_config": config})
        with pytest.raises(CheckpointError, match=rf"evil.pt: cannot build its model: _target_ '{target}' is not "
                                                  "one of the project's model classes"):
            load_model(path, "cpu")
        assert not marker.exists()

    def test_the_torch_load_payload_is_real(self, tmp_path):
        # The crafted torch.load above would have created its marker had it been called: the refusal matters.
        config, marker = crafted_configs(tmp_path)["torch.load"]
        module, _, name = config["_target_"].rpartition(".")
        getattr(importlib.import_module(module), name)(config["f"], weights_only=False)
        assert marker.exists()

    @pytest.mark.parametrize("where", ["inputs", "widths", "decoder_widths"])
    def test_a_nested_target_inside_an_argument_is_refused(self, tmp_path, where):
        marker = tmp_path / "pwned"
        evil = {"_target_": "os.system", "command": f"touch {marker}"}
        value = evil if where == "inputs" else [8, {"deeper": [evil]}]
        path = save_checkpoint(tmp_path / "evil.pt", {**_state(), "model_config": {**SMALL_MODEL, where: value}})
        with pytest.raises(CheckpointError, match=rf"evil.pt: .*argument '{where}' of fcndepth.models.fcn.DepthFCN "
                                                  "holds a nested _target_"):
            load_model(path, "cpu")
        assert not marker.exists()

    @pytest.mark.parametrize("extra", [{"bogus": 1}, {"_partial_": True}, {"_args_": ["image"]}])
    def test_an_argument_the_class_does_not_take_is_refused(self, tmp_path, extra):
        path = save_checkpoint(tmp_path / "c.pt", {**_state(), "model_config": {**SMALL_MODEL, **extra}})
        with pytest.raises(CheckpointError, match=rf"c.pt: .*fcndepth.models.fcn.DepthFCN takes no argument\(s\) "
                                                  rf"\['{next(iter(extra))}'\]"):
            load_model(path, "cpu")

    def test_a_flow_class_is_no_model(self, tmp_path):
        flow_class = {"_target_": "fcndepth.flow.zero.ZeroFlow"}
        path = save_checkpoint(tmp_path / "c.pt", {**_state(), "model_config": flow_class})
        with pytest.raises(CheckpointError, match="_target_ 'fcndepth.flow.zero.ZeroFlow' is not one of the project's "
                                                  "model classes"):
            load_model(path, "cpu")

    def test_the_allow_lists_are_the_conf_folders(self):
        assert {_yaml(MODEL_DIR, n)["_target_"] for n in MODEL_NAMES} == set(allowed_targets("model"))
        assert {_yaml(FLOW_DIR, n)["_target_"] for n in FLOW_NAMES} <= set(allowed_targets("flow"))
        assert allowed_targets("flow")["fcndepth.flow.cache.CachedFlow"] == {"backend"}
        assert not any(allowed_targets("model").values())

    @pytest.mark.parametrize("name", MODEL_NAMES)
    def test_every_conf_model_round_trips(self, tmp_path, name):
        config = _yaml(MODEL_DIR, name)
        module, _, cls_name = config["_target_"].rpartition(".")
        torch.manual_seed(0)
        model = getattr(importlib.import_module(module), cls_name)(**{k: v for k, v in config.items()
                                                                     if k != "_target_"})
        info = {**meta(), "inputs": model.inputs, "model_name": name}
        path = save_checkpoint(tmp_path / f"{name}.pt", {"model": model.state_dict(), "model_config": config,
                                                        "meta": info})
        loaded, got = load_model(path, "cpu")
        assert type(loaded) is type(model) and got["model_name"] == name and not loaded.training
        want, have = model.state_dict(), loaded.state_dict()
        assert want.keys() == have.keys()
        for key in want:
            torch.testing.assert_close(have[key], want[key], rtol=0, atol=0, equal_nan=True)

    @pytest.mark.parametrize("name", FLOW_NAMES)
    def test_every_conf_flow_builds_from_meta(self, tmp_path, name):
        config = _yaml(FLOW_DIR, name)
        if "cache_dir" in config:  # stored resolved, as the train task writes it
            config["cache_dir"] = str(tmp_path / "flow")
        backend = build_flow_from_meta(config, tmp_path / "c.pt")
        assert f"{type(backend).__module__}.{type(backend).__name__}" == config["_target_"]

    @pytest.mark.parametrize("target", ["numpy.savetxt", "os.system", "shutil.copyfile"])
    def test_a_foreign_flow_target_is_refused(self, tmp_path, target):
        config, marker = crafted_configs(tmp_path)[target]
        with pytest.raises(CheckpointError, match=rf"c.pt: cannot build its flow backend: _target_ '{target}'"):
            build_flow_from_meta(config, tmp_path / "c.pt")
        cached = {"_target_": "fcndepth.flow.cache.CachedFlow", "cache_dir": str(tmp_path), "backend": config}
        with pytest.raises(CheckpointError, match=rf"c.pt: cannot build its flow backend: _target_ '{target}'"):
            build_flow_from_meta(cached, tmp_path / "c.pt")
        assert not marker.exists()

    def test_a_flow_nests_only_where_its_yaml_does(self, tmp_path):
        zero = {"_target_": "fcndepth.flow.zero.ZeroFlow"}
        with pytest.raises(CheckpointError, match="argument 'preset' of fcndepth.flow.dis.DISFlow holds a nested"):
            build_flow_from_meta({"_target_": "fcndepth.flow.dis.DISFlow", "preset": zero}, tmp_path / "c.pt")
        twice = {"_target_": "fcndepth.flow.cache.CachedFlow", "cache_dir": str(tmp_path),
                 "backend": {"_target_": "fcndepth.flow.cache.CachedFlow", "cache_dir": str(tmp_path),
                             "backend": zero}}
        with pytest.raises(CheckpointError, match="argument 'backend' of fcndepth.flow.cache.CachedFlow holds a"):
            build_flow_from_meta(twice, tmp_path / "c.pt")


class TestConfigHash:
    BASE: ClassVar[dict] = {"model": {"widths": [1, 2]}, "data": {"root": "/a", "n": 3},
                            "trainer": {"lr": 1e-3, "resume": None}, "seed": 0, "paths": {"output_dir": "/x"}}

    def test_ignores_where_things_lie_and_the_resume_switch(self):
        other = {**self.BASE, "data": {"root": "/b", "n": 3}, "trainer": {"lr": 1e-3, "resume": "auto"},
                 "paths": {"output_dir": "/y"}}
        assert config_hash(self.BASE) == config_hash(other)

    def test_changes_with_what_the_model_learns(self):
        assert config_hash(self.BASE) != config_hash({**self.BASE, "trainer": {"lr": 1e-2, "resume": None}})
        assert config_hash(self.BASE) != config_hash({**self.BASE, "seed": 1})

    def test_options_added_later_hash_like_their_absence_at_their_neutral_value(self):
        # A run trained before road_anchor / zoom_prob existed resumes under the newer yamls, which hold them off.
        newer = {**self.BASE, "model": {"widths": [1, 2], "road_anchor": False},
                 "trainer": {"lr": 1e-3, "resume": None, "zoom_prob": 0.0, "max_zoom": 1.3}}
        assert config_hash(self.BASE) == config_hash(newer)
        assert config_hash(self.BASE) != config_hash({**newer, "model": {"widths": [1, 2], "road_anchor": True}})
        assert config_hash(self.BASE) != config_hash({**newer, "trainer": {"lr": 1e-3, "zoom_prob": 0.5}})
        styled = {**newer, "model": {"widths": [1, 2], "style_aug": "none", "style_aug_p": 0.5}}
        assert config_hash(self.BASE) == config_hash(styled)
        assert config_hash(self.BASE) != config_hash({**newer, "model": {"widths": [1, 2], "style_aug": "dsu"}})
