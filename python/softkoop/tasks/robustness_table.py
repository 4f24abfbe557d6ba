"""The robustness suite's table: median and worst over seeds per (controller, task, scenario).

Rows come from the suite's JSON lines (:func:`softkoop.tasks.robustness.run_suite`); the newest
line of each (controller, task, scenario, seed) counts (:func:`latest_lines`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softkoop.tasks.robustness_scenarios import GRID_TASKS, step_scenarios

__all__ = ["latest_lines", "suite_table", "write_page"]

MARK = "<!-- table -->"
GRID_OPEN, GRID_CLOSE = "<!-- grid table -->", "<!-- /grid table -->"


def latest_lines(lines) -> list[dict]:
    """The newest of each (controller, task, scenario, seed) among ``lines`` (in order)."""
    latest = {}
    for r in lines:
        latest[(r["controller"], r["task"], r["scenario"], r["seed"])] = r
    return list(latest.values())


def _fmt(v, scale=1.0):
    return "—" if v is None else f"{v * scale:.3g}"


def _median_worst(vals, scale=1.0) -> str:
    """ "median / worst" of ``vals``; None entries (never / failed) make the worst "never"."""
    if all(v is None for v in vals):
        return "never"
    if any(v is None for v in vals):
        return f"{_fmt(float(np.median([v for v in vals if v is not None])), scale)} / never"
    return f"{_fmt(float(np.median(vals)), scale)} / {_fmt(max(vals), scale)}"


def suite_table(lines, *, tasks=None) -> list[str]:
    """Markdown table rows (header first) of ``lines``, grouped by (controller, task, scenario);
    ``tasks`` restricts the rows. Grid rows give the RMSE as % of the cell edge too."""
    groups: dict = {}
    for r in lines:
        if tasks is None or r["task"] in tasks:
            groups.setdefault((r["controller"], r["task"], r["scenario"]), []).append(r)
    rows = [
        "| controller | task | scenario | seeds | worst RMSE median / worst [mm] "
        "| RMSE % of edge median / worst | tip to 1 cm median / worst [s] "
        "| recovery median / worst [s] | ctrl median / p99 / max [ms] "
        "| ctrl CPU median / max [ms] | QP failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (ctrl, task, scen), rs in sorted(groups.items()):
        w = [r["worst_rmse_m"] for r in rs]
        wr = _median_worst(w, 1e3) if any(v is not None for v in w) else "failed (see error)"
        pe = (
            _median_worst([r.get("rmse_percent_of_edge") for r in rs])
            if task in GRID_TASKS
            else "—"
        )
        tr = _median_worst([r["time_to_1cm_s"] for r in rs]) if task == "tip" else "—"
        rr = _median_worst([r["recovery_s"] for r in rs]) if scen in step_scenarios else "—"
        med = [r["ctrl_ms_median"] for r in rs if r.get("ctrl_ms_median") is not None]
        p99 = [r["ctrl_ms_p99"] for r in rs if r.get("ctrl_ms_p99") is not None]
        mx = [r["ctrl_ms_max"] for r in rs if r.get("ctrl_ms_max") is not None]
        cm = (
            f"{_fmt(float(np.median(med)) if med else None)} / "
            f"{_fmt(max(p99) if p99 else None)} / {_fmt(max(mx) if mx else None)}"
        )
        # the controller's CPU time (ctrl_cpu_ms_*): its work without the waits for a core
        cmed = [r["ctrl_cpu_ms_median"] for r in rs if r.get("ctrl_cpu_ms_median") is not None]
        cmx = [r["ctrl_cpu_ms_max"] for r in rs if r.get("ctrl_cpu_ms_max") is not None]
        cpu = (
            f"{_fmt(float(np.median(cmed)) if cmed else None)} / {_fmt(max(cmx) if cmx else None)}"
        )
        qf = sum(int(r.get("qp_failures") or 0) for r in rs)
        rows.append(
            f"| {ctrl} | {task} | {scen} | {len(rs)} | {wr} | {pe} | {tr} | {rr} | {cm} | {cpu} "
            f"| {qf} |"
        )
    return rows


def write_page(lines, path: Path) -> None:
    """Regenerate the tables of the results page ``path`` from ``lines``: the grid tasks'
    between ``<!-- grid table -->`` and ``<!-- /grid table -->`` (if the page has them), the
    rest after the final ``<!-- table -->`` mark. The text around them stays."""
    path = Path(path)
    text = path.read_text() if path.exists() else "# Control robustness suite\n\n"
    head = text.split(MARK)[0]
    rest = None
    if GRID_OPEN in head and GRID_CLOSE in head:
        before, after = head.split(GRID_OPEN, 1)
        grid_rows = suite_table(lines, tasks=GRID_TASKS)
        head = before + GRID_OPEN + "\n" + "\n".join(grid_rows) + "\n" + GRID_CLOSE
        head += after.split(GRID_CLOSE, 1)[1]
        rest = [t for t in {r["task"] for r in lines} if t not in GRID_TASKS]
    path.write_text(head + MARK + "\n" + "\n".join(suite_table(lines, tasks=rest)) + "\n")
