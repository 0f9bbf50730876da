"""``task=train``: Ctrl-C saves the run and ``trainer.resume=auto`` finishes it, through the real CLI on the tiny
virtual city (the fixture ``tiny_data_dir`` of tests/tasks/conftest.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.training_helpers import cli_env, run_cli


@pytest.mark.slow
def test_ctrl_c_saves_and_resume_auto_finishes_the_run(tmp_path, tiny_data_dir):
    import signal
    import time

    run = tmp_path / "run"
    args = ["task=train", "data=virtual_city_tiny", "model=fcn_flow_small", "trainer=tiny", "trainer.epochs=200",
            "trainer.progress=false", "device=cpu", f"hydra.run.dir={run}"]
    # A shell starts background jobs with SIGINT ignored, and a child inherits that (Python then installs no
    # KeyboardInterrupt handler): restore the default so the test also runs under `cmd &` or nohup.
    proc = subprocess.Popen([sys.executable, "-m", "fcndepth", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=cli_env(tmp_path, tiny_data_dir), cwd=tmp_path,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 180
    while not (run / "history.json").is_file():  # the first epoch is done
        assert proc.poll() is None and time.monotonic() < deadline, "training did not start"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0, out[-3000:]
    assert "interrupted: saved" in out and "trainer.resume=" in out, out[-2000:]
    saved = load_checkpoint_meta(run / "checkpoints" / "last.pt")
    assert 1 <= saved["epoch"] < 200

    # Continue in the same folder, asking for one epoch more than were done: it finishes from the checkpoint.
    more = saved["epoch"] + 1
    out = run_cli([*args[:4], f"trainer.epochs={more}", *args[5:], "trainer.resume=auto"], tmp_path, tiny_data_dir)
    assert f"resumed from {run / 'checkpoints' / 'last.pt'}: epoch {saved['epoch']}" in out.stdout
    final = load_checkpoint_meta(run / "checkpoints" / "last.pt")
    assert final["epoch"] == more and final["step"] > saved["step"]


def load_checkpoint_meta(path: Path) -> dict:
    from fcndepth.checkpoint import load_checkpoint

    state = load_checkpoint(path)
    return {"epoch": state["epoch"], "step": state["step"]}
