"""Generation and sweeps as Dask tasks on a 2-worker LocalCluster (loopback)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.data_standin import standin_config

from softkoop.config import ConfigError
from softkoop.data import generate, open_dataset
from softkoop.sweep import load_sweep_spec, run_sweep

TESTS = Path(__file__).resolve().parents[1]


def test_generate_on_dask_equals_local(tmp_path, dask_client):
    cfg = standin_config(n_train=14, n_validation=4, chunk_size=3)
    local = open_dataset(generate(cfg, tmp_path / "local", progress=False).path)
    rep = generate(cfg, tmp_path / "dask", client=dask_client, progress=False)
    assert rep.chunks_generated == 6
    ds = open_dataset(rep.path)
    pids = {json.loads(p.read_text())["pid"] for p in (rep.path / "commits").glob("*.json")}
    assert os.getpid() not in pids  # the chunks really ran on the workers
    np.testing.assert_array_equal(ds.load("all").y, local.load("all").y)
    np.testing.assert_array_equal(ds.load("all").u, local.load("all").u)
    assert generate(cfg, rep.path, client=dask_client, progress=False).chunks_generated == 0


def _spec(tmp_path, **sweep):
    return {
        "sweep": {
            "name": "quad",
            "task": "helpers.sweep_tasks:quadratic",
            "metric": "loss",
            "x": "model.a",
            **sweep,
        },
        "base": {"b": 0.0, "log": str(tmp_path / "calls.log"), "model": {"a": 0}},
        "grid": {"model.a": [0, 1, 2, 3], "b": [0.0, 0.5]},
    }


def _calls(tmp_path):
    p = tmp_path / "calls.log"
    return p.read_text().splitlines() if p.exists() else []


def test_sweep_table_plot_and_resume(tmp_path, dask_client):
    out = tmp_path / "sweep"
    res = run_sweep(_spec(tmp_path), out, client=dask_client, progress=False)
    assert (res.ran, res.skipped, res.failed) == (8, 0, 0)
    with open(res.table) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8 and set(rows[0]) >= {"run", "model.a", "b", "status", "wall_s", "loss"}
    for r in rows:
        a, b = int(r["model.a"]), float(r["b"])
        assert r["status"] == "done" and float(r["loss"]) == (a - 1) ** 2 + b
        run_dir = out / "runs" / r["run"]
        assert json.loads((run_dir / "config.json").read_text())["config"]["model"]["a"] == a
        assert (run_dir / "DONE").exists() and (run_dir / "artifact.txt").read_text() == "ok"
    assert {int(r["pid"]) for r in rows}.isdisjoint({os.getpid()})
    assert res.plot is not None and res.plot.stat().st_size > 1000
    assert len(_calls(tmp_path)) == 8

    again = run_sweep(_spec(tmp_path), out, client=dask_client, progress=False)
    assert (again.ran, again.skipped) == (0, 8) and len(_calls(tmp_path)) == 8
    # An interrupted point (no DONE marker) is the only one re-run.
    (out / "runs" / rows[3]["run"] / "DONE").unlink()
    third = run_sweep(_spec(tmp_path), out, client=dask_client, progress=False)
    assert (third.ran, third.skipped) == (1, 7) and len(_calls(tmp_path)) == 9
    # Changing the base config changes every run id: nothing stale is reused.
    spec = _spec(tmp_path)
    spec["base"]["extra"] = 1
    assert run_sweep(spec, out, client=dask_client, progress=False).ran == 8


def test_sweep_failures_are_recorded_and_retried(tmp_path, dask_client):
    spec = _spec(tmp_path)
    spec["base"]["fail_on"] = 2
    res = run_sweep(spec, tmp_path / "s", client=dask_client, progress=False)
    failed = [r for r in res.rows if r["status"] == "failed"]
    assert (
        res.failed == 2
        and len(failed) == 2
        and all("planned failure at a=2" in r["error"] for r in failed)
    )
    assert "RuntimeError" in (tmp_path / "s" / "runs" / failed[0]["run"] / "error.txt").read_text()
    again = run_sweep(spec, tmp_path / "s", client=dask_client, progress=False)
    assert again.ran == 2 and again.failed == 2


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda s: s["sweep"].pop("task"), "'sweep.task' is required"),
        (lambda s: s["sweep"].update(tsak="x"), r"'sweep.tsak' is unknown .*did you mean 'task'"),
        (
            lambda s: s["grid"].update({"b": []}),
            r"'grid.b': value \[\] is not allowed; expected a non-empty array",
        ),
        (lambda s: s["grid"].update({"b": 3}), r"'grid.b': value 3 is not allowed"),
        (
            lambda s: s["sweep"].update(x="c"),
            r"'sweep.x': value 'c' is not allowed; allowed: 'model.a', 'b'",
        ),
        (lambda s: s["sweep"].update(task="nocolon"), r"expected 'module:callable'"),
    ],
)
def test_bad_sweep_specs(tmp_path, mutate, match):
    spec = _spec(tmp_path)
    mutate(spec)
    with pytest.raises(ConfigError, match=match):
        load_sweep_spec(spec)


def test_sweep_cli_on_its_own_local_cluster(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(f'b = 0.0\nlog = "{tmp_path / "calls.log"}"\n[model]\na = 0\n')
    spec = tmp_path / "spec.toml"
    spec.write_text(
        '[sweep]\nname = "cli"\ntask = "helpers.sweep_tasks:quadratic"\nout = "result"\n'
        'base_config = "base.toml"\n[grid]\n"model.a" = [1, 3]\n'
    )
    env = dict(os.environ)
    # softkoop comes from the installed package (or the caller's PYTHONPATH); tests/ holds the
    # helpers package with the stand-in simulator module
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")])
    res = subprocess.run(
        [sys.executable, "-m", "softkoop", "sweep", str(spec), "--workers", "2", "--no-progress"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["ran"] == 2 and summary["failed"] == 0
    with open(tmp_path / "result" / "results.csv") as fh:
        assert sorted(float(r["loss"]) for r in csv.DictReader(fh)) == [0.0, 4.0]
    assert (tmp_path / "result" / "summary.png").exists()


def test_edmd_sweep_over_delays(tmp_path, dask_client):
    """The built-in EDMD task on a shared stand-in dataset: the linear stand-in is identified exactly
    with 0 delays, so every point's validation error is at round-off level."""
    pytest.importorskip("softkoop.edmd")
    data = generate(
        standin_config(n_train=6, n_validation=2, n_steps=60), tmp_path / "data", progress=False
    )
    spec = {
        "sweep": {"name": "edmd", "task": "softkoop.sweep:edmd_task", "metric": "val_error"},
        "base": {"dataset_dir": str(data.path), "edmd": {"degree": 1}},
        "grid": {"edmd.delays": [0, 1, 2]},
    }
    res = run_sweep(spec, tmp_path / "sweep", client=dask_client, progress=False)
    assert res.failed == 0, [r.get("error") for r in res.rows]
    by_d = {r["edmd.delays"]: r for r in res.rows}
    assert by_d[0]["val_error"] < 1e-8 and by_d[0]["n_pairs"] == 6 * 60
    assert by_d[2]["n_features"] > by_d[1]["n_features"] > by_d[0]["n_features"]


def test_cli_uses_an_existing_scheduler(tmp_path, dask_client, capsys):
    from softkoop.cli import main

    address = dask_client.scheduler.address
    cfg = tmp_path / "d.toml"
    cfg.write_text(
        '[system]\nkind = "custom"\nfactory = "helpers.data_standin:make"\n'
        "[dataset]\nn_train = 6\nn_steps = 10\nchunk_size = 2\n"
    )
    assert (
        main(
            [
                "data",
                "generate",
                str(cfg),
                "--out",
                str(tmp_path / "ds"),
                "--scheduler",
                address,
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["chunks_generated"] == 3
    pids = {json.loads(p.read_text())["pid"] for p in (tmp_path / "ds" / "commits").glob("*.json")}
    assert os.getpid() not in pids
    spec = tmp_path / "s.toml"
    spec.write_text(
        f'[sweep]\ntask = "helpers.sweep_tasks:quadratic"\n[base]\nb = 1.0\nlog = "{tmp_path / "l"}"\n'
        '[grid]\n"model.a" = [0, 2]\n'
    )
    assert (
        main(
            [
                "sweep",
                str(spec),
                "--out",
                str(tmp_path / "sw"),
                "--scheduler",
                address,
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["ran"] == 2


def test_unreachable_scheduler_is_a_clear_error():
    from softkoop.data.cluster import dask_client

    with pytest.raises(ConnectionError, match="scheduler: cannot connect to 'tcp://127.0.0.1:1'"):
        with dask_client("tcp://127.0.0.1:1", timeout=1):
            pass
    with pytest.raises(ValueError, match="n_workers: expected a positive integer, got 0"):
        with dask_client(n_workers=0):
            pass
