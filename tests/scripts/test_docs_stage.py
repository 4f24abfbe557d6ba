"""scripts/docs_stage.py: an executed notebook copy is reused only when it was made from the same
source (SHA-256 in its metadata); otherwise the notebook is executed, and the copy it writes
carries the digest of its source."""

import importlib.util
import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")

_root = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("docs_stage", _root / "scripts" / "docs_stage.py")
S = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(S)
NOTEBOOKS = sorted((_root / "notebooks").glob("*.ipynb"))


def _copy(path, digest):
    nb = nbformat.read(path, as_version=4)
    nb.metadata[S.DIGEST_KEY] = {"source_sha256": digest}
    nb.cells[0].source += "\n\n(executed copy)"
    return nb


def test_only_fresh_copies_are_reused(tmp_path, monkeypatch):
    executed = tmp_path / "executed"
    executed.mkdir()
    fresh, stale, missing = NOTEBOOKS[:3], NOTEBOOKS[3], NOTEBOOKS[4]
    for path in fresh:
        nbformat.write(_copy(path, S.source_digest(path)), executed / path.name)
    nbformat.write(_copy(stale, "0" * 64), executed / stale.name)
    ran = []

    def fake_execute(path, timeout):
        ran.append(path.name)
        return nbformat.read(path, as_version=4)

    monkeypatch.setattr(S, "_execute", fake_execute)
    out = tmp_path / "out"
    S._stage_notebooks(out, executed, timeout=10)
    assert ran == [stale.name, missing.name]
    for path in NOTEBOOKS:
        nb = nbformat.read(out / path.name, as_version=4)
        assert nb.metadata[S.DIGEST_KEY]["source_sha256"] == S.source_digest(path)
        assert ("(executed copy)" in nb.cells[0].source) == (path in fresh)
