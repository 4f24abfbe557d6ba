"""Figures of the thesis experiments, from plain arrays (matplotlib, saved as PNG and PDF).

Each ``plot_*`` function takes numpy arrays (no model objects), returns a
:class:`matplotlib.figure.Figure` and never calls ``show``; :func:`save_figure` writes it in
every requested format. Units are metres and seconds. Thesis figure numbers are given so a run
report can be read next to the thesis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from softkoop._validation import as_array

__all__ = [
    "save_figure",
    "plot_shapes",
    "plot_tip_distance",
    "plot_tracking_errors",
    "plot_rmse_bars",
    "plot_prediction_error",
    "plot_prediction_traces",
    "plot_grid_shapes",
    "plot_timing",
]

_MODEL_COLOURS = {"edmd": "tab:green", "deep": "tab:blue"}


def _plt():
    import matplotlib.pyplot as plt

    return plt


def save_figure(
    fig, directory, name: str, formats: Sequence[str] = ("png", "pdf"), dpi: int = 150
) -> list[Path]:
    """Write ``fig`` as ``directory/name.<fmt>`` for every format; returns the paths.

    The figure is closed afterwards (long runs make many figures).
    """
    plt = _plt()
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    if not formats:
        raise ValueError("formats: give at least one format, e.g. ('png', 'pdf')")
    paths = []
    for fmt in formats:
        p = d / f"{name}.{fmt}"
        fig.savefig(p, dpi=dpi, bbox_inches="tight")
        paths.append(p)
    plt.close(fig)
    return paths


def _pts(a, name):
    a = as_array(a, name)
    return a.reshape(-1, 3)


def plot_shapes(shapes: Mapping[str, Mapping[str, np.ndarray]], *, title: str | None = None):
    """Final 3-D shapes against their reference envelopes (thesis fig. 4.4).

    Parameters
    ----------
    shapes : mapping name -> {"final": (n, 3), "reference": (n, 3), optional "target": (k, 3),
        optional "models": {model: (n, 3)}}
        ``final`` (or each entry of ``models``) is the closed-loop tracking-point positions at the
        end of the run, ``reference`` the reachable reference (drawn as a thick grey envelope),
        ``target`` the hand-drawn curve it was shot for (dashed).
    """
    plt = _plt()
    n = len(shapes)
    if n == 0:
        raise ValueError("shapes: nothing to plot")
    fig = plt.figure(figsize=(4.2 * n, 4.6))
    for i, (name, d) in enumerate(shapes.items()):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        ref = _pts(d["reference"], f"{name}.reference")
        ax.plot(
            ref[:, 0],
            ref[:, 1],
            ref[:, 2],
            color="0.6",
            lw=14,
            alpha=0.35,
            solid_capstyle="round",
            label="reference",
        )
        if "target" in d and d["target"] is not None:
            tgt = _pts(d["target"], f"{name}.target")
            ax.plot(tgt[:, 0], tgt[:, 1], tgt[:, 2], "k--", lw=1, label="letter")
        models = dict(d.get("models", {}))
        if "final" in d:
            models.setdefault("final", d["final"])
        for label, fin in models.items():
            f = _pts(fin, f"{name}.{label}")
            ax.plot(
                f[:, 0],
                f[:, 1],
                f[:, 2],
                "-o",
                ms=3,
                lw=2,
                color=_MODEL_COLOURS.get(label, None),
                label=label,
            )
        allp = np.vstack([ref] + [_pts(v, "p") for v in models.values()])
        c = 0.5 * (allp.max(0) + allp.min(0))
        r = max(0.5 * float(np.max(allp.max(0) - allp.min(0))), 0.1)
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(f"'{name}'")
        ax.view_init(elev=15, azim=-80)
        if i == 0:
            ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def plot_tip_distance(
    t, distances: Mapping[str, np.ndarray], *, tol: float = 0.01, title: str | None = None
):
    """Euclidean tip–target distance over time, one line per model (thesis fig. 4.3).

    Labels are ``"<model> ..."``; a label containing "reachable" is drawn dashed (distance to
    the reachable projection of an unreachable target).
    """
    plt = _plt()
    t = as_array(t, "t", ndim=1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, d in distances.items():
        d = as_array(d, f"distances[{label!r}]", shape=(t.shape[0],))
        model = label.split()[0]
        ax.plot(
            t,
            d,
            "--" if "reachable" in label else "-",
            lw=2,
            color=_MODEL_COLOURS.get(model),
            label=label,
        )
    ax.axhline(tol, color="k", ls=":", lw=1, label=f"{tol * 100:g} cm")
    ax.axvline(0.5, color="0.5", ls="--", lw=1, label="0.5 s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|p_{tip} - p_{ref}\|_2$ [m]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(title or "tip set-point tracking")
    return fig


def plot_tracking_errors(t, y, reference, *, title: str | None = None, skip_static: bool = True):
    """Distance of every tracking point from its reference over time (thesis fig. 4.5).

    ``y`` (T, 3·n) or (T, n, 3), ``reference`` (3·n,) or (n, 3). The clamped base point (always
    0) is skipped by default, as in the thesis.
    """
    plt = _plt()
    t = as_array(t, "t", ndim=1)
    P = as_array(y, "y").reshape(t.shape[0], -1, 3)
    R = _pts(reference, "reference")
    err = np.linalg.norm(P - R[None], axis=2)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for j in range(P.shape[1]):
        if skip_static and np.all(err[:, j] == 0):
            continue
        ax.plot(t, np.maximum(err[:, j], 1e-9), label=f"TP{j + 1}")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|p - p_ref| [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    ax.set_title(title or "tracking-point error")
    return fig


def plot_rmse_bars(
    rmse: Mapping[str, np.ndarray], *, title: str | None = None, target_m: float | None = None
):
    """Per-tracking-point RMSE in x, y, z as grouped bars, one panel per model (tables 4.1/4.2).

    ``rmse`` maps a label to an (n_points, 3) array [m]; the static base point is left out.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(rmse), figsize=(4.5 * len(rmse), 3.3), squeeze=False)
    for ax, (label, r) in zip(axes[0], rmse.items()):
        r = as_array(r, f"rmse[{label!r}]", ndim=2)
        idx = np.arange(1, r.shape[0])
        for a, (axis, col) in enumerate(zip("xyz", ("tab:green", "tab:red", "tab:blue"))):
            ax.bar(idx + (a - 1) * 0.27, r[1:, a] * 1e3, width=0.27, color=col, label=axis)
        if target_m is not None:
            ax.axhline(
                target_m * 1e3, color="k", ls=":", lw=1, label=f"target {target_m * 1e3:g} mm"
            )
        ax.set_xticks(idx)
        ax.set_xticklabels([f"TP{i + 1}" for i in idx])
        ax.set_ylabel("RMSE [mm]")
        ax.set_title(label)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _log_time_axes(ax, ylabel: str, title: str) -> None:
    """Time on x, a log y axis with grid and legend: the error-over-time figures' axes."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)


def plot_prediction_error(t, errors: Mapping[str, np.ndarray], *, title: str | None = None):
    """Mean prediction error over time, eq. 2.14 (thesis fig. 2.7; also 3.3/3.7 for deep)."""
    plt = _plt()
    t = as_array(t, "t", ndim=1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, e in errors.items():
        e = as_array(e, f"errors[{label!r}]", shape=(t.shape[0],))
        ax.plot(t, e, lw=1.5, label=label)
    _log_time_axes(ax, r"Error$_{mean}$ (eq. 2.14) [m/L]", title or "open-loop prediction error")
    return fig


def plot_prediction_traces(
    t, y_true, predictions: Mapping[str, np.ndarray], *, point: int = -1, title: str | None = None
):
    """x, y, z of one tracking point: physics against model rollouts (thesis fig. 3.4)."""
    plt = _plt()
    t = as_array(t, "t", ndim=1)
    Yt = as_array(y_true, "y_true").reshape(t.shape[0], -1, 3)
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    for a, ax in enumerate(axes):
        ax.plot(t, Yt[:, point, a], "k", lw=2, label="physics")
        for label, yp in predictions.items():
            P = as_array(yp, f"predictions[{label!r}]").reshape(t.shape[0], -1, 3)
            ax.plot(t, P[:, point, a], "--", lw=1.5, color=_MODEL_COLOURS.get(label), label=label)
        ax.set_ylabel(f"{'xyz'[a]} [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title or "validation rollout, tip")
    return fig


def plot_grid_shapes(
    shapes: Mapping[str, Mapping[str, np.ndarray]], *, edge_length: float | None = None
):
    """Grid final shape (points) against the reference surface points (thesis fig. 4.6, left),
    and the RMSE over time when ``"t"`` and ``"rmse"`` are given (right)."""
    plt = _plt()
    n = len(shapes)
    fig = plt.figure(figsize=(9, 3.8 * n))
    for i, (name, d) in enumerate(shapes.items()):
        ax = fig.add_subplot(n, 2, 2 * i + 1, projection="3d")
        ref = _pts(d["reference"], f"{name}.reference")
        fin = _pts(d["final"], f"{name}.final")
        ax.scatter(ref[:, 0], ref[:, 1], ref[:, 2], s=18, c="0.6", alpha=0.6, label="reference")
        ax.scatter(fin[:, 0], fin[:, 1], fin[:, 2], s=6, c="tab:green", label="final")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        head = (
            name
            if "rmse_percent" not in d
            else f"{name}: steady RMSE {d['rmse_percent']:.2f}% of edge"
        )
        ax.set_title(head, fontsize=9)
        if i == 0:
            ax.legend(fontsize=7)
        ax2 = fig.add_subplot(n, 2, 2 * i + 2)
        if "t" in d and "rmse" in d:
            ax2.plot(d["t"], np.asarray(d["rmse"]) * 1e3, lw=1.5)
            ax2.set_yscale("log")
        ax2.set_xlabel("t [s]")
        ax2.set_ylabel("RMSE [mm]")
        ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def plot_timing(
    steps, physics_s, koopman_s, *, thesis: Mapping[str, Sequence[float]] | None = None
):
    """Wall time against the number of steps, physics vs Koopman model (thesis fig. 2.8)."""
    plt = _plt()
    steps = as_array(steps, "steps", ndim=1)
    ph = as_array(physics_s, "physics_s", shape=(steps.shape[0],))
    ko = as_array(koopman_s, "koopman_s", shape=(steps.shape[0],))
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.loglog(steps, ph, "o-", label="physics (C++ rod)")
    ax.loglog(steps, ko, "s-", label="Koopman linear model")
    if thesis:
        ax.loglog(
            thesis["steps"],
            thesis["physics_s"],
            "o:",
            color="0.5",
            label="thesis physics (PyElastica)",
        )
        ax.loglog(thesis["steps"], thesis["koopman_s"], "s:", color="0.7", label="thesis Koopman")
    ax.set_xlabel("steps")
    ax.set_ylabel("wall time [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("simulation time")
    return fig


def plot_recovery(
    t,
    errors: Mapping[str, np.ndarray],
    *,
    step_s: float,
    tol: float,
    title: str | None = None,
):
    """A task's error over time per scenario, the scenario's step and the recovery tolerance
    marked (the robustness suite's recovery figure).

    ``errors`` maps a scenario to its error (T,) [m] (the tip's distance to the set point, a
    shape's largest point distance or a grid's RMSE over the points)."""
    plt = _plt()
    t = as_array(t, "t", ndim=1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, e in errors.items():
        e = as_array(e, f"errors[{label!r}]", shape=(t.shape[0],))
        ax.plot(t, np.maximum(e, 1e-9), lw=1.5, label=label)
    ax.axvline(step_s, color="0.5", ls="--", lw=1, label=f"step at {step_s:g} s")
    ax.axhline(tol, color="k", ls=":", lw=1, label=f"{tol * 1e3:g} mm")
    _log_time_axes(ax, "error [m]", title or "recovery after the scenario's step")
    return fig


def plot_validation_panels(
    panels: Mapping[str, Mapping[str, np.ndarray]], *, dt: float, title=None
):
    """Open-loop prediction error (eq. 2.14, mean over trajectories) on several data sets side by
    side, one panel per set; a curve labelled "physics floor" is drawn dashed black (the plant
    against itself under tiny input noise)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.5), squeeze=False)
    for ax, (name, curves) in zip(axes[0], panels.items()):
        for label, e in curves.items():
            e = as_array(e, f"panels[{name!r}][{label!r}]", ndim=1)
            floor = label == "physics floor"
            ax.plot(
                dt * np.arange(e.shape[0]),
                np.maximum(e, 1e-16),
                "k--" if floor else "-",
                lw=1.2 if floor else 1.8,
                label=label,
            )
        _log_time_axes(ax, r"Error$_{mean}$ (eq. 2.14) [m/L]", name)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
