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


def test_the_suite_tip_has_no_stable_planar_equilibrium_and_the_slowest_mode_wins(arm):
    # every exact planar equilibrium of the suite's tip whirls away when held on the plant:
    # the check reports it, and the reference is the candidate whose out-of-plane mode grows
    # slowest (within the margin, the smallest inputs)
    r = stable_tip_reference(arm, TIP_TARGET, seeds=(0,), n_starts=10, hold_s=6.0)
    assert r.n_candidates >= 3 and not r.stable and r.n_stable == 0
    rates = np.array([c["growth_per_s"] for c in r.candidates])
    assert np.all(np.isfinite(rates)) and rates.max() > 2 * rates.min()  # the ranking matters
    assert r.growth_per_s == rates[r.chosen] <= 1.1 * rates.min()
    amp = np.array([c["max_abs_input"] for c in r.candidates])
    near = rates <= 1.1 * rates.min()
    assert amp[r.chosen] == amp[near].min()
    assert np.abs(r.inputs).max() == pytest.approx(amp[r.chosen])
    # its reference is its exact equilibrium: the tip at the set point, at the set point's azimuth
    P = r.reference.reshape(-1, 3)
    assert np.linalg.norm(P[-1] - TIP_TARGET) <= 2e-3
    assert r.candidates[r.chosen]["planar_tip_error_m"] <= 2e-3
    phi = np.arctan2(TIP_TARGET[1], TIP_TARGET[0])
    np.testing.assert_allclose(P[:, 0] * np.sin(phi), P[:, 1] * np.cos(phi), atol=1e-9)


def test_the_choice_ranks_stable_then_slowest_then_falls_back():
    from softkoop.tasks.stable_tip import _choose

    amp = np.array([0.9, 0.5, 0.7, 0.6])
    growth = np.array([5.0, 40.0, 5.2, 4.9])
    drift = np.array([0.3, 0.1, 0.2, 0.4])
    reach = np.zeros(4)
    # a stable candidate wins over any rate
    ok = np.array([False, True, False, False])
    assert _choose(ok, np.zeros(4), amp, growth, reach, drift, 2e-3, 0.1) == (1, True)
    # none stable: within 10 % of the slowest (4.9), the smallest inputs (index 3: 0.6 < 0.7)
    none = np.zeros(4, dtype=bool)
    assert _choose(none, np.zeros(4), amp, growth, reach, drift, 2e-3, 0.1) == (3, True)
    # margin 0: the slowest alone; a candidate whose equilibrium misses the set point is skipped
    missed = np.array([0.0, 0.0, 0.0, 1.0])
    assert _choose(none, np.zeros(4), amp, growth, missed, drift, 2e-3, 0.0) == (0, True)
    # every equilibrium misses: the least drifting, without a reference
    assert _choose(none, np.zeros(4), amp, growth, np.ones(4), drift, 2e-3, 0.1) == (1, False)


def test_bad_arguments_name_themselves(arm):
    with pytest.raises(ValueError, match="tip"):
        stable_tip_reference(arm, [0.1, 0.2])
    with pytest.raises(ValueError, match="drift_window_s"):
        stable_tip_reference(arm, TIP_TARGET, hold_s=1.0, drift_window_s=2.0)
    with pytest.raises(ValueError, match="growth_margin"):
        stable_tip_reference(arm, TIP_TARGET, growth_margin=-0.1)
    with pytest.raises(ValueError, match="tip: no planar equilibrium"):
        stable_tip_reference(arm, [0.0, 0.0, 2.0], seeds=(0,), n_starts=3)


def _suite_tip_reference(arm, monkeypatch, held):
    """The suite's tip reference and shot inputs when the selection returns ``held``."""
    import softkoop.tasks.robustness_references as refs

    monkeypatch.setattr(refs, "stable_tip_reference", lambda *a, **k: held)
    out = refs.arm_references(arm, ("tip",), seed=0, threads=1)
    assert out.stability["tip"] is held
    return out.reference["tip"], out.shot_inputs["tip"]


@pytest.mark.parametrize("stable", [True, False])
def test_the_suite_tracks_the_chosen_tip_reference_stable_or_slowest(arm, monkeypatch, stable):
    # a stable reference when there is one, else the slowest-growing unstable one: both are used
    from softkoop.tasks.stable_tip import StableTipReference

    held = StableTipReference(
        reference=np.linspace(0.0, 1.0, arm.n_outputs),
        inputs=np.full(arm.n_inputs, 0.1),
        stable=stable,
        tip_error_m=1e-4 if stable else 0.5,
        drift_m=1e-6 if stable else 0.2,
        n_candidates=3,
        n_stable=int(stable),
        growth_per_s=-1.0 if stable else 4.8,
    )
    reference, inputs = _suite_tip_reference(arm, monkeypatch, held)
    np.testing.assert_array_equal(reference, held.reference)
    np.testing.assert_array_equal(inputs, held.inputs)
