"""softkoop.tasks.stable_tip: the tip reference chosen among the equilibria by a hold on the plant."""

import numpy as np
import pytest

from softkoop import shapes
from softkoop.tasks.robustness_references import TIP_TARGET
from softkoop.tasks.stable_tip import stable_tip_reference


@pytest.fixture(scope="module")
def arm():
    import softkoop.rod as rod

    return rod.soft_arm(torque_scale=80.0)


def _small_bend_tip(model, value=0.1, azimuth=1.1):
    """A set point that a small uniform muscle value reaches (planar statics, rotated)."""
    st = shapes.ArmPlanarStatics(model.config)
    lateral, axial = st.nodes(np.full(st.n_control_points, value))[-1]
    return np.array([lateral * np.cos(azimuth), lateral * np.sin(azimuth), axial])


def test_a_small_bend_is_held_with_the_tip_at_the_set_point(arm):
    tip = _small_bend_tip(arm)
    r = stable_tip_reference(arm, tip, seeds=(0,), n_starts=8, hold_s=4.0)
    assert r.stable and r.n_stable >= 1
    # the reference is what the plant holds: its tip is the set point, and it has settled
    assert np.linalg.norm(r.reference.reshape(-1, 3)[-1] - tip) <= 2e-3
    assert r.tip_error_m <= 2e-3 and r.drift_m <= 1e-3
    assert r.inputs.shape == (arm.n_inputs,) and np.abs(r.inputs).max() <= 1.0
    assert len(r.candidates) == r.n_candidates


def test_the_suite_tip_has_no_stable_planar_equilibrium(arm):
    # every exact planar equilibrium of the suite's tip whirls away when held on the plant:
    # the check reports it instead of returning a shape the plant cannot hold
    r = stable_tip_reference(arm, TIP_TARGET, seeds=(0,), n_starts=10, hold_s=6.0)
    assert r.n_candidates >= 3 and not r.stable and r.n_stable == 0
    assert r.drift_m > 1e-3
    assert r.drift_m == min(c["drift_m"] for c in r.candidates)


def test_bad_arguments_name_themselves(arm):
    with pytest.raises(ValueError, match="tip"):
        stable_tip_reference(arm, [0.1, 0.2])
    with pytest.raises(ValueError, match="drift_window_s"):
        stable_tip_reference(arm, TIP_TARGET, hold_s=1.0, drift_window_s=2.0)
    with pytest.raises(ValueError, match="tip: no planar equilibrium"):
        stable_tip_reference(arm, [0.0, 0.0, 2.0], seeds=(0,), n_starts=3)


def test_the_suite_tracks_a_stable_tip_reference_when_there_is_one(arm, monkeypatch):
    import softkoop.tasks.robustness_references as refs
    from softkoop.tasks.stable_tip import StableTipReference

    held = StableTipReference(
        reference=np.arange(arm.n_outputs, dtype=float),
        inputs=np.full(arm.n_inputs, 0.1),
        stable=True,
        tip_error_m=1e-4,
        drift_m=1e-6,
        n_candidates=3,
        n_stable=1,
    )
    monkeypatch.setattr(refs, "stable_tip_reference", lambda *a, **k: held)
    out = refs.arm_references(arm, ("tip",), seed=0, threads=1)
    np.testing.assert_array_equal(out.reference["tip"], held.reference)
    np.testing.assert_array_equal(out.shot_inputs["tip"], held.inputs)
    assert out.stability["tip"] is held
