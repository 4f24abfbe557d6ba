"""`softkoop data generate|info` in-process through softkoop.cli.main, and the built-in sweep task."""

from __future__ import annotations

import json


from softkoop.cli import main
from softkoop.config import tomllib
from softkoop.sweep import dataset_task

CONFIG = """
[system]
kind = "custom"
factory = "helpers.data_standin:make"
[schedule]
kind = "chirp"
f0 = 1.0
f1 = 3.0
[dataset]
n_train = 5
n_validation = 2
duration = 0.3
chunk_size = 4
"""


def test_generate_and_info(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    assert (
        main(
            [
                "data",
                "generate",
                str(cfg),
                "--out",
                str(tmp_path / "ds"),
                "--seed",
                "3",
                "--no-progress",
            ]
        )
        == 0
    )
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_trajectories"] == 7 and rep["chunks_generated"] == 2
    assert main(["data", "info", str(tmp_path / "ds"), "--json", "--verify"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (
        info["complete"]
        and info["n_steps"] == 30
        and info["root_seed"] == 3
        and info["corrupt_chunks"] == []
    )
    assert info["schedule"]["kind"] == "chirp"
    assert main(["data", "info", str(tmp_path / "ds")]) == 0
    assert "n_trajectories" in capsys.readouterr().out


def test_errors_exit_2_with_message(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG.replace("n_train = 5", "n_train = 5\nlength = 3"))
    assert main(["data", "generate", str(cfg), "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert (
        "'dataset.length' is unknown (value 3)" in err
        and "allowed keys in [dataset]: chunk_size" in err
    )
    assert (
        main(["data", "generate", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "ds")])
        == 2
    )
    assert "does not exist" in capsys.readouterr().err
    assert main(["data", "info", str(tmp_path)]) == 2
    assert "is not a softkoop dataset" in capsys.readouterr().err


def test_builtin_dataset_sweep_task(tmp_path):
    cfg = tomllib.loads(CONFIG)
    m = dataset_task(cfg, tmp_path)
    assert (
        m["n_trajectories"] == 7 and m["trajectories_per_s"] > 0 and 0 < m["y_rms"] <= m["y_absmax"]
    )
    assert (tmp_path / "data" / "COMPLETE").exists()
