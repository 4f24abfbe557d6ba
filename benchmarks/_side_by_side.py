"""Timing helpers shared by the side-by-side engine benchmarks (bench_rod.py, bench_grid.py):
median wall/CPU time of alternated repeated blocks, the per-step figures + ratios of one case,
and the case's JSON line."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time

from softkoop import _core

# rod kernel ISA: capped by SOFTKOOP_ISA (or its alias SOFTKOOP_ROD_ISA), read once
MACHINE = {
    "cores": os.cpu_count(),
    "processor": platform.processor(),
    "python": platform.python_version(),
    "rod_isa": _core.isa("rod"),
}


def timed_pairs(ref_block, sk_block, n_blocks: int):
    """Median wall and CPU seconds of n_blocks calls of each engine's block, the blocks alternated
    (ref, sk, ref, sk, ...) so that slow phases of a shared VM (either engine's per-step time
    drifts over seconds) fall on both alike. Returns ((ref_wall, ref_cpu),
    (sk_wall, sk_cpu), pair_ratios): the block medians and each adjacent pair's wall-time ratio
    ref/sk."""
    rw, rc, sw, sc = [], [], [], []
    for _ in range(n_blocks):
        for block, wall, cpu in ((ref_block, rw, rc), (sk_block, sw, sc)):
            w0, c0 = time.perf_counter(), time.process_time()
            block()
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
    pairs = [r / s for r, s in zip(rw, sw)]
    med = statistics.median
    return (med(rw), med(rc)), (med(sw), med(sc)), pairs


def per_step_figures(ref, sk, steps_ref: int, steps_sk: int, unit: str = "us") -> dict:
    """Per-step times of PyElastica (ref) and softkoop (sk), each a (wall_s, cpu_s) block median,
    in `unit` ("us" or "ms"), with the wall and CPU ratios (> 1: softkoop faster)."""
    scale = {"us": 1e6, "ms": 1e3}[unit]
    (rw, rc), (sw, sc) = ref, sk
    return {
        f"pyelastica_{unit}_per_step": scale * rw / steps_ref,
        f"softkoop_{unit}_per_step": scale * sw / steps_sk,
        "ratio": (rw / steps_ref) / (sw / steps_sk),
        f"pyelastica_cpu_{unit}_per_step": scale * rc / steps_ref,
        f"softkoop_cpu_{unit}_per_step": scale * sc / steps_sk,
        "ratio_cpu": (rc / steps_ref) / (sc / steps_sk),
    }


def min_median_max(values, scale: float = 1.0) -> list:
    """[min, median, max] of ``values`` times ``scale``: the spread of a case's pair ratios."""
    return [scale * min(values), scale * statistics.median(values), scale * max(values)]


def emit(out: dict) -> dict:
    """Print one case's record ``out`` as a JSON line, with the 1-minute load average and
    MACHINE added (the load at the case's end), and return it."""
    out.update(load_average_1min=os.getloadavg()[0], machine=MACHINE)
    print(json.dumps(out), flush=True)
    return out
