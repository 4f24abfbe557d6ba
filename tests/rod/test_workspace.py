"""`RodSystem.step(dt, n)` writes the rods' diagnostic workspace (strains, stresses, rates) on
its last step only — the earlier ones are overwritten before Python can look. What Python sees
after the call must therefore be exactly what n single steps leave: state, strains, stresses,
forces and energies, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod


def _everything(sk):
    d = sk.rod_data(0)
    out = {k: np.asarray(v) for k, v in d.items() if k != "energy"}
    out.update({f"energy_{k}": np.asarray(v) for k, v in d["energy"].items()})
    out["position"] = np.array(sk.position(0))
    out["velocity"] = np.array(sk.velocity(0))
    out["omega"] = np.array(sk.omega(0))
    out["director"] = np.array(sk.director(0))
    return out


@pytest.mark.parametrize("n_e, dt", [(20, 1e-4), (100, 5e-5)])
@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
def test_bulk_step_equals_single_steps(n_e, dt, stepper):
    model = rod.soft_arm(n_elements=n_e, dt=dt, sample_dt=100 * dt, torque_scale=40.0)
    u = np.random.default_rng(3).uniform(-1, 1, model.n_inputs)
    bulk, single = model.system(), model.system()
    bulk.set_inputs(u)
    single.set_inputs(u)
    bulk.step(dt, 250, stepper=stepper)
    for _ in range(250):
        single.step(dt, stepper=stepper)
    a, b = _everything(bulk), _everything(single)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    # the run did move the arm and bend it (so the comparison is not between two rest states)
    assert np.abs(a["kappa"]).max() > 1e-2
    assert np.abs(a["position"][-1] - [0.0, 0.0, 1.0]).max() > 1e-3


def test_simulate_matches_single_steps():
    model = rod.soft_arm(n_elements=30, torque_scale=40.0)
    U = np.random.default_rng(5).uniform(-1, 1, (4, model.n_inputs))
    res = model.simulate(U, record=("positions",))
    sk = model.system()
    for t in range(U.shape[0]):
        sk.set_inputs(U[t])
        for _ in range(model.steps_per_sample):
            sk.step(model.dt)
        assert np.array_equal(res.positions[t + 1], np.asarray(sk.position(0)))
