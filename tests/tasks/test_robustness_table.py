"""softkoop.tasks.robustness_table: median / worst over seeds, and the results page."""

import json

from softkoop.tasks.robustness_table import latest_lines, suite_table, write_page

REC = {
    "controller": "model_only",
    "task": "C",
    "scenario": "input_bias",
    "time_to_1cm_s": None,
    "ctrl_ms_median": 0.5,
    "ctrl_ms_max": 3.0,
    "ctrl_ms_p99": 1.0,
    "qp_failures": 1,
}
LINES = [
    dict(REC, seed=0, worst_rmse_m=0.002, recovery_s=0.4),
    dict(REC, seed=1, worst_rmse_m=0.004, recovery_s=None),
]
GRID = [
    dict(
        REC,
        task="fold",
        scenario="nominal",
        seed=s,
        worst_rmse_m=w,
        recovery_s=None,
        rmse_percent_of_edge=p,
    )
    for s, w, p in ((0, 0.001, 0.5), (1, 0.003, 1.5))
]


def test_page_groups_seeds(tmp_path):
    page = tmp_path / "control.md"
    page.write_text("# head\n\nkept text\n")
    write_page(LINES, page)
    text = page.read_text()
    assert text.startswith("# head\n\nkept text\n<!-- table -->")
    assert (
        "| model_only | C | input_bias | 2 | 3 / 4 | — | — | 0.4 / never | 0.5 / 1 / 3 | — / — "
        "| 2 |" in text
    )
    json.dumps(LINES)


def test_grid_rows_go_to_their_own_section(tmp_path):
    page = tmp_path / "control.md"
    page.write_text("# head\n\n## Grid\n<!-- grid table -->\nSTALE\n<!-- /grid table -->\n\nmid\n")
    write_page(LINES + GRID, page)
    text = page.read_text()
    grid_part, arm_part = text.split("<!-- table -->")
    assert "STALE" not in grid_part and "\nmid\n" in grid_part
    assert "| model_only | fold | nominal | 2 | 2 / 3 | 1 / 1.5 | — | — |" in grid_part
    assert "fold" not in arm_part and "| model_only | C | input_bias |" in arm_part


def test_failed_runs_and_latest_lines():
    failed = dict(REC, seed=0, worst_rmse_m=None, recovery_s=None, error="RuntimeError: x")
    rows = suite_table([failed])
    assert "failed (see error)" in rows[-1]
    newer = dict(LINES[0], worst_rmse_m=0.001)
    assert latest_lines(LINES + [newer]) == [newer, LINES[1]]


def test_cpu_time_column():
    lines = [
        dict(LINES[0], ctrl_cpu_ms_median=0.4, ctrl_cpu_ms_max=2.0),
        dict(LINES[1], ctrl_cpu_ms_median=0.6, ctrl_cpu_ms_max=1.5),
    ]
    assert "| 0.5 / 1 / 3 | 0.5 / 2 | 2 |" in suite_table(lines)[-1]
