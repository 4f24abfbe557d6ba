"""softkoop.tasks.path_builds: the path identification of a suite's tasks, in this process or in
worker processes with the same results, and the task controller of a build."""

import time
import warnings

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop.path_approach import PathApproach
from softkoop.tasks.path_builds import (
    PathBuilds,
    build_path,
    path_rounds,
    path_task_controller,
)

# a short path on a small arm: one step of two short runs (the real rounds are tested in
# tests/test_path_identification.py; here only where they run and what comes back)
TINY = dict(start=1.0, step=0.5, runs_per_step=2, run_steps=40, ramp_steps=10, approach_steps=20)


@pytest.fixture(scope="module")
def arm_data():
    arm = rod.soft_arm(n_elements=6)
    Y, U = piecewise_data(arm, n_runs=6, n_levels=6, hold=20, amplitude=0.3, seed=2)
    refs = {"a": Y[1][-1], "b": Y[3][-1]}
    return arm, (Y, U), refs


def _jobs(data, refs):
    return {k: (data, r, 0) for k, r in refs.items()}


@pytest.mark.slow  # two spawned workers import softkoop
def test_worker_processes_give_the_builds_of_one_process(arm_data):
    arm, data, refs = arm_data
    kw = dict(option="kinematic_path_qramp_direct_noise", delays=1, degree=1, settings=TINY)
    done = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped base: constant channels of the q fit
        here = PathBuilds(arm, _jobs(data, refs), processes=1, **kw).result()
        there = PathBuilds(arm, _jobs(data, refs), processes=2, **kw)
        there = there.result(on_done=lambda k, b: done.append(k))
    assert list(there) == ["a", "b"] and sorted(done) == ["a", "b"]
    for key in refs:
        a, b = here[key], there[key]
        assert a.rounds == b.rounds == "kinematic_path_qramp"  # the direct option's rounds
        assert a.result.steps == b.result.steps and len(a.result.steps) >= 1
        assert a.result.model is not None and b.result.model is None  # not sent back
        assert len(a.data[0]) == len(b.data[0])
        for x, y in zip(a.data[0] + a.data[1], b.data[0] + b.data[1]):
            np.testing.assert_array_equal(x, y)
        assert (a.via is None) == (b.via is None)
        if a.via is not None:
            np.testing.assert_array_equal(a.via, b.via)
        s = b.summary()
        assert s["path_reached_alpha"] == a.result.reached_alpha and s["path_build_s"] > 0
        assert s["path_fell_back"] is False and a.fell_back is b.fell_back is False
        # the task controller refits the build's model: the same inputs from either build
        ctrls = [
            path_task_controller(
                x,
                rod_model=arm,
                reference=refs[key],
                option="kinematic_path_qramp_direct_noise",
                delays=1,
                degree=1,
            )
            for x in (a, b)
        ]
        assert isinstance(ctrls[0], PathApproach) and ctrls[0].via is None  # direct: no hold
        y0 = data[0][0][0]
        np.testing.assert_array_equal(ctrls[0].control(y0), ctrls[1].control(y0))


def test_the_rounds_of_a_build_must_match_the_option(arm_data):
    arm, data, refs = arm_data
    assert path_rounds("kinematic_path_qramp_direct") == "kinematic_path_qramp"
    assert path_rounds("kinematic_path") == "kinematic_path"
    with pytest.raises(ValueError, match="option: expected one of"):
        path_rounds("kinematic_sensor_noise")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        build = build_path(
            arm,
            data,
            refs["a"],
            0,
            option="kinematic_path_qramp",
            delays=1,
            degree=1,
            settings=TINY,
        )
    with pytest.raises(ValueError, match="build: it ran the kinematic_path_qramp rounds"):
        path_task_controller(
            build, rod_model=arm, reference=refs["a"], option="kinematic_path", delays=1, degree=1
        )


def test_worker_processes_refuse_what_they_cannot_rebuild_or_return(arm_data):
    arm, data, refs = arm_data
    kw = dict(delays=1, degree=1, processes=2)
    with pytest.raises(TypeError, match="processes: worker processes rebuild the plant"):
        PathBuilds(object(), _jobs(data, refs), option="kinematic_path", **kw)
    with pytest.raises(ValueError, match="processes: the kinematic_path_prior rounds"):
        PathBuilds(arm, _jobs(data, refs), option="kinematic_path_prior", **kw)
    with pytest.raises(ValueError, match="processes"):
        PathBuilds(arm, _jobs(data, refs), option="kinematic_path", delays=1, degree=1, processes=0)


@pytest.mark.slow  # two spawned workers
def test_cancel_terminates_the_builds_in_flight(arm_data):
    arm, data, refs = arm_data
    # rounds far longer than the test: only terminating the workers ends them
    long = dict(TINY, runs_per_step=50, run_steps=100_000)
    builds = PathBuilds(
        arm,
        _jobs(data, refs),
        option="kinematic_path",
        delays=1,
        degree=1,
        processes=2,
        settings=long,
    )
    workers = list(builds._pool._processes.values())
    assert len(workers) == 2 and all(p.is_alive() for p in workers)
    deadline = time.monotonic() + 60.0
    while not all(f.running() for f in builds._futures.values()):  # handed to the workers
        assert time.monotonic() < deadline
        time.sleep(0.05)
    tic = time.monotonic()
    builds.cancel()
    assert time.monotonic() - tic < 10.0
    assert not any(p.is_alive() for p in workers)
    with pytest.raises(RuntimeError, match="result: the builds were cancelled"):
        builds.result()


@pytest.mark.slow  # two spawned workers
def test_a_build_that_falls_back_is_flagged_and_warned_in_the_parent(arm_data):
    arm, data, refs = arm_data
    never = dict(TINY, accept_m=1e-12, max_steps=1)  # no step can be accepted
    kw = dict(option="kinematic_path", delays=1, degree=1, settings=never)
    with pytest.warns(UserWarning, match="falls back to the open-loop data"):
        here = build_path(arm, data, refs["a"], 0, **kw)
    assert here.fell_back and here.summary()["path_fell_back"] is True
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        there = PathBuilds(arm, _jobs(data, refs), processes=2, **kw).result()
    messages = [str(w.message) for w in caught if "PathBuilds" in str(w.message)]
    for key in refs:
        assert there[key].fell_back and there[key].summary()["path_fell_back"] is True
        assert any(f"build {key!r} (seed 0)" in m and "open-loop data" in m for m in messages)
