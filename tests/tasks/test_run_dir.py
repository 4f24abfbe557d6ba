"""softkoop.tasks.run_dir, and softkoop.tasks.run over an existing run: the previous run is
replaced only by a finished one, never lost to a failed, interrupted or killed run."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest
from helpers.toy_jobs import HAVE_DEEP, HAVE_EDMD, HAVE_MPC, toy_config, use_stand_in_mpc

import softkoop
from softkoop import tasks
from softkoop.config import ConfigError
from softkoop.tasks import arm as arm_task
from softkoop.tasks import run_dir

TESTS = pathlib.Path(__file__).resolve().parents[1]
needs_job = pytest.mark.skipif(
    not (HAVE_MPC and (HAVE_EDMD or HAVE_DEEP)), reason="needs DenseMPC and an identifier"
)


def _previous_run(path: pathlib.Path) -> pathlib.Path:
    """A finished-looking run directory: marker, metrics.json and a figure."""
    run_dir.publish_run_dir(run_dir.new_partial_run_dir(path), path)
    (path / "metrics.json").write_text('{"old": true}\n')
    (path / "figures").mkdir()
    (path / "figures" / "old.png").write_bytes(b"png")
    return path


def _assert_previous_run_intact(path: pathlib.Path) -> None:
    assert json.loads((path / "metrics.json").read_text()) == {"old": True}
    assert (path / "figures" / "old.png").read_bytes() == b"png"
    assert (path / run_dir.RUN_MARKER).is_file()


def test_run_directory_is_never_overwritten_without_force(tmp_path):
    d = tmp_path / "run"
    run_dir.publish_run_dir(run_dir.new_partial_run_dir(d), d)
    (d / "metrics.json").write_text("{}")
    with pytest.raises(run_dir.RunDirectoryExists, match="--force"):
        run_dir.check_run_dir(d)
    assert (d / "metrics.json").exists()
    new = run_dir.new_partial_run_dir(d)
    run_dir.publish_run_dir(new, d, force=True)
    assert not (d / "metrics.json").exists() and (d / run_dir.RUN_MARKER).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing left beside it
    other = tmp_path / "precious"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    with pytest.raises(run_dir.RunDirectoryExists, match="not written by `softkoop run`"):
        run_dir.check_run_dir(other, force=True)
    with pytest.raises(run_dir.RunDirectoryExists, match="not written by `softkoop run`"):
        run_dir.publish_run_dir(run_dir.new_partial_run_dir(other), other, force=True)
    assert (other / "thesis.tex").read_text() == "x"


def test_a_bad_value_fails_before_the_run_directory_is_touched(tmp_path):
    out = _previous_run(tmp_path / "run")
    with pytest.raises(ConfigError, match="'edmd'.*delays"):
        tasks.run(toy_config(edmd={"delays": -2}), out, force=True, progress=False)
    if HAVE_DEEP:
        with pytest.raises(ConfigError, match="'deep.options'.*activation"):
            tasks.run(
                toy_config(models=["deep"], deep={"options": {"activation": "sigmoidal"}}),
                out,
                force=True,
                progress=False,
            )
    _assert_previous_run_intact(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no partial run was started


@needs_job
def test_an_interrupted_run_leaves_the_previous_run_and_a_finished_one_replaces_it(
    tmp_path, monkeypatch
):
    use_stand_in_mpc(monkeypatch)
    out = _previous_run(tmp_path / "run")
    cfg = toy_config(models=["edmd" if HAVE_EDMD else "deep"], run={"tasks": ["tip"]})
    real = arm_task._closed_loop_task

    def interrupt(*a, **k):  # Ctrl-C in the closed-loop stage, after dataset and identification
        raise KeyboardInterrupt

    monkeypatch.setattr(arm_task, "_closed_loop_task", interrupt)
    with pytest.raises(KeyboardInterrupt):
        tasks.run(cfg, out, force=True, progress=False)
    _assert_previous_run_intact(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # the partial run was removed
    monkeypatch.setattr(arm_task, "_closed_loop_task", real)
    res = tasks.run(cfg, out, force=True, progress=False)
    assert res.path == out
    m = json.loads((out / "metrics.json").read_text())
    assert m == res.metrics and "old" not in m
    assert not (out / "figures" / "old.png").exists() and (out / "report.md").is_file()
    assert (out / "dataset").is_dir() and (out / run_dir.RUN_MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # nothing left beside it


@needs_job
def test_a_killed_run_leaves_the_previous_run(tmp_path):
    """SIGKILL ``softkoop run --force`` once it has started writing: the previous run stays."""
    out = _previous_run(tmp_path / "run")
    cfg = tmp_path / "toy.toml"
    models = ", ".join(f'"{m}"' for m, ok in (("edmd", HAVE_EDMD), ("deep", HAVE_DEEP)) if ok)
    cfg.write_text(f"""[run]
name = "toy"
threads = 1
models = [{models}]
tasks = ["tip"]
[data.system]
kind = "custom"
factory = "helpers.standins:make_toy_arm"
[data.schedule]
kind = "piecewise"
hold = 0.1
[data.dataset]
n_train = 40
n_steps = 400
chunk_size = 1
[deep]
epochs = 50
[figures]
formats = ["png"]
""")
    env = dict(os.environ)
    pkg_root = pathlib.Path(softkoop.__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), str(pkg_root), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "softkoop",
            "run",
            str(cfg),
            "--out",
            str(out),
            "--force",
            "--quiet",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        partial = []
        while time.monotonic() < deadline and proc.poll() is None:
            partial = [p for p in tmp_path.glob(".run.partial-*") if (p / "dataset").exists()]
            if partial:
                break
            time.sleep(0.02)
        assert partial, (
            f"the run wrote no partial directory (rc {proc.poll()}): {proc.stderr.read().decode()[-2000:]}"
        )
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _assert_previous_run_intact(out)
    assert not (out / "dataset").exists()
