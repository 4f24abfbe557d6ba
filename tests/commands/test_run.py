"""``softkoop run``: clean exit code 2 on a bad config or run directory, and the previous run
is never lost to a run that could not start."""

import json

import pytest
from helpers.toy_jobs import HAVE_DEEP

from softkoop.cli import main
from softkoop.tasks import run_dir


def _previous_run(path):
    run_dir.publish_run_dir(run_dir.new_partial_run_dir(path), path)
    (path / "metrics.json").write_text('{"old": true}\n')
    return path


def test_cli_refuses_existing_run_dir(tmp_path, capsys):
    from softkoop.cli import main

    d = tmp_path / "out"
    d.mkdir()
    (d / "keep.txt").write_text("x")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nmodels = ["deep"]\n[data.dataset]\nn_train = 2\nn_steps = 5\n')
    if not HAVE_DEEP:
        pytest.skip("needs DeepKoopman for config resolution")
    assert main(["run", str(cfg), "--out", str(d), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (d / "keep.txt").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[run]\nmodels = ["deep"]\nnmae = "x"\n[data.dataset]\nn_train = 2\nn_steps = 5\n'
    )
    assert main(["run", str(bad), "--out", str(tmp_path / "new"), "--quiet"]) == 2
    assert "run.nmae" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def _run_force_over_a_previous_run(tmp_path, capsys, toml: str) -> str:
    """``softkoop run CONFIG --out RUN --force`` over a previous run: exit code 2, the previous
    run untouched and nothing written beside it; returns stderr."""
    out = _previous_run(tmp_path / "run")
    cfg = tmp_path / "config.toml"
    cfg.write_text(toml)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["run", str(cfg), "--out", str(out), "--force", "--quiet"]) == 2
    assert json.loads((out / "metrics.json").read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    return capsys.readouterr().err


def test_a_bad_value_over_an_existing_run_is_rc_2_and_keeps_it(tmp_path, capsys):
    err = _run_force_over_a_previous_run(
        tmp_path,
        capsys,
        '[run]\nmodels = ["edmd"]\ntasks = ["tip"]\n[edmd]\n'
        "delays = -2\n[data.dataset]\nn_train = 2\nn_steps = 5\n",
    )
    assert "edmd" in err and "delays" in err


def test_a_dt_above_the_stability_limit_is_rc_2_as_in_data_generate(tmp_path, capsys):
    pytest.importorskip("softkoop.rod")
    data = tmp_path / "data.toml"
    data.write_text(
        '[system]\nkind = "arm"\n[system.overrides]\ndt = 1e-3\n[dataset]\nn_train = 2\nn_steps = 5\n'
    )
    assert (
        main(["data", "generate", str(data), "--out", str(tmp_path / "ds"), "--no-progress"]) == 2
    )
    assert "stability" in capsys.readouterr().err
    err = _run_force_over_a_previous_run(
        tmp_path,
        capsys,
        '[run]\nmodels = ["edmd"]\ntasks = ["tip"]\n[data.system]\n'
        'kind = "arm"\n[data.system.overrides]\ndt = 1e-3\n'
        "[data.dataset]\nn_train = 2\nn_steps = 5\n",
    )
    assert "stability" in err and "dt" in err
