"""SIGKILL the generator subprocess mid-run, re-run the same command, check resume and data."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from helpers.data_standin import standin_config

from softkoop.data import IncompleteDatasetError, generate, open_dataset

TESTS = Path(__file__).resolve().parents[1]

CONFIG = """
[system]
kind = "custom"
factory = "helpers.data_standin:make"
[system.overrides]
delay = 0.08           # s per trajectory: the run lasts ~4 s, long enough to be killed mid-way on a loaded machine

[schedule]
kind = "piecewise"
hold = 0.1

[dataset]
n_train = 40
n_validation = 8
n_steps = 40
chunk_size = 4
seed = 7
"""


def _env():
    env = dict(os.environ)
    # softkoop comes from the installed package (or the caller's PYTHONPATH); tests/ holds the
    # helpers package with the stand-in simulator module
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    return env


def _cli(*args, **kw):
    return [sys.executable, "-m", "softkoop", *args]


def test_sigkill_mid_run_then_resume(tmp_path):
    cfg_path = tmp_path / "data.toml"
    cfg_path.write_text(CONFIG)
    out = tmp_path / "ds"
    proc = subprocess.Popen(
        _cli("data", "generate", str(cfg_path), "--out", str(out), "--no-progress"),
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    commits = out / "commits"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if commits.is_dir() and len(list(commits.glob("chunk-*.json"))) >= 3:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.01)
        else:
            raise AssertionError("generator made no progress in 60 s")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "COMPLETE").exists()
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in commits.glob("chunk-*.json")}
    assert 3 <= len(before) < 12

    # The killed dataset is refused as a whole and only committed chunks are visible in part.
    try:
        open_dataset(out)
        raise AssertionError("an interrupted dataset opened as complete")
    except IncompleteDatasetError as exc:
        assert f"{len(before)} of 12 chunks committed" in str(exc)
    part = open_dataset(out, allow_partial=True)
    assert len(part.indices("all")) == 4 * len(before)
    info = subprocess.run(
        _cli("data", "info", str(out), "--json"), env=_env(), capture_output=True, text=True
    )
    assert info.returncode == 3 and json.loads(info.stdout)["complete"] is False

    # A changed config must not be mixed into the interrupted run.
    bad = subprocess.run(
        _cli("data", "generate", str(cfg_path), "--out", str(out), "--seed", "8", "--no-progress"),
        env=_env(),
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "dataset.seed: existing 7, requested 8" in bad.stderr

    # Same command again: resumes, skips the committed chunks, finishes.
    res = subprocess.run(
        _cli("data", "generate", str(cfg_path), "--out", str(out)),
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout.strip().splitlines()[-1])
    assert (
        report["chunks_skipped"] >= len(before)
        and report["chunks_generated"] == 12 - report["chunks_skipped"]
    )
    assert f"resuming {out}: " in res.stderr
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in commits.glob("chunk-*.json")}
    assert all(after[k] == v for k, v in before.items())  # committed chunks were not redone
    assert len(after) == 12 and (out / "COMPLETE").exists()

    ds = open_dataset(out)
    assert ds.verify() == []
    ref_cfg = standin_config(
        n_train=40, n_validation=8, n_steps=40, chunk_size=4, seed=7, delay=0.0
    )
    ref = open_dataset(generate(ref_cfg, tmp_path / "ref", progress=False).path)
    np.testing.assert_array_equal(ds.load("all").y, ref.load("all").y)
    np.testing.assert_array_equal(ds.load("all").u, ref.load("all").u)
    info = subprocess.run(
        _cli("data", "info", str(out), "--verify"), env=_env(), capture_output=True, text=True
    )
    assert info.returncode == 0 and "complete" in info.stdout


def test_ctrl_c_stops_cleanly_and_resumes(tmp_path):
    cfg_path = tmp_path / "data.toml"
    cfg_path.write_text(CONFIG)
    out = tmp_path / "ds"
    proc = subprocess.Popen(
        _cli("data", "generate", str(cfg_path), "--out", str(out), "--no-progress"),
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not (out / "commits").is_dir() or not list((out / "commits").glob("chunk-*.json")):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "softkoop: interrupted" in err
    assert not (out / "COMPLETE").exists()
    n_before = len(list((out / "commits").glob("chunk-*.json")))
    res = subprocess.run(
        _cli("data", "generate", str(cfg_path), "--out", str(out), "--no-progress"),
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["chunks_skipped"] >= n_before
    assert open_dataset(out).complete
