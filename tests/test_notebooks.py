"""The narrative notebooks run end to end without errors (small sizes, public API)."""

import hashlib
import os
import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_all_five_notebooks_are_present():
    names = [p.stem for p in NOTEBOOKS]
    assert names == [
        "01_cantilever_edmd",
        "02_arm_edmd",
        "03_deep_koopman",
        "04_shape_control",
        "05_grid",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    # The kernel imports softkoop the same way the tests do (installed package, or the
    # caller's PYTHONPATH for in-tree development builds).
    # Figures go inline (PNG outputs, no display needed), as the documentation site shows them.
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    client = nbclient.NotebookClient(
        nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors
    # every code cell ran
    assert all(c.get("execution_count") for c in nb.cells if c.cell_type == "code")
    keep = os.environ.get("SOFTKOOP_EXECUTED_NOTEBOOKS")
    if keep:  # scripts/docs_stage.py renders this copy instead of executing the notebook again
        nb.metadata["softkoop"] = {"source_sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
        pathlib.Path(keep).mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, pathlib.Path(keep) / path.name)
