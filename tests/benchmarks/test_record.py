"""benchmarks/_record.py: `--record` appends each printed JSON line, unchanged, behind the commit,
machine and time fields, and passes all output through to the terminal."""

import importlib.util
import io
import json
import pathlib
import sys

_root = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("_record", _root / "benchmarks" / "_record.py")
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)


def test_json_lines_are_appended_with_the_record_fields(tmp_path, monkeypatch):
    terminal = io.StringIO()
    monkeypatch.setattr(sys, "stdout", terminal)
    monkeypatch.setattr(R, "RESULTS_DIR", tmp_path)
    (tmp_path / "bench_x.jsonl").write_text('{"case": "older"}\n')
    path = R.tee_json_lines("/somewhere/bench_x.py")
    print("progress text")
    print(json.dumps({"case": "a", "ratio": 1.5}))
    sys.stdout.write('{"case": "b", ')  # a line written in two pieces
    sys.stdout.write('"ratio": 2.0}\n')
    assert path == tmp_path / "bench_x.jsonl"
    assert terminal.getvalue().count("\n") == 3 and "progress text" in terminal.getvalue()
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["case"] for r in rows] == ["older", "a", "b"]
    for row, ratio in zip(rows[1:], (1.5, 2.0)):
        assert row["ratio"] == ratio
        assert row["commit"] == R.commit() and row["commit"] != "unknown"
        assert row["machine_id"].endswith(" cores") and row["measured"].endswith("UTC")
        assert row["source_note"].startswith("bench_x.py")
