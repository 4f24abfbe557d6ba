"""HelicalBucklingBC in the C++ engine against pyelastica 1.0.0, in the shape of the upstream
helical buckling example (both ends driven together and twisted, then held), scaled down."""

import numpy as np
import pytest

pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_comparison import assert_same_motion, recorder, run_both, straight_rod  # noqa: E402
from helpers.elastica_scripts import simulator_class  # noqa: E402

DT = 1e-4
TWIST = 0.05


def _helical_buckling(ea, n_steps=1500):
    Sim = simulator_class(ea, "Constraints", "Damping", "CallBacks")

    sim = Sim()
    rod = straight_rod(ea, n=20, length=1.0, radius=0.02)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.HelicalBucklingBC,
        constrained_position_idx=(0, -1),
        constrained_director_idx=(0, -1),
        twisting_time=TWIST,
        slack=0.1,
        number_of_rotations=2,
    )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.2, time_step=DT)
    store = {}
    sim.collect_diagnostics(rod).using(recorder(ea, 50), step_skip=50, store=store)
    sim.finalize()
    ea.integrate(ea.PositionVerlet(), sim, n_steps * DT, n_steps, progress_bar=False)
    store["directors"] = [rod.director_collection.copy()]
    return store


def test_helical_buckling_follows_pyelastica():
    ref, got = run_both(_helical_buckling)
    assert got["time"][-1] > 2 * TWIST  # twisting and holding phases both ran
    assert_same_motion(ref, got, moved=1e-2)
    np.testing.assert_allclose(got["directors"], ref["directors"], rtol=0, atol=1e-9)
    # After the twist the ends sit where the BC puts them (slack/2 inwards each).
    np.testing.assert_allclose(got["position"][-1][0, [0, -1]], [0.05, 0.95], atol=1e-12)


def test_end_data_match_pyelastica():
    import elastica

    x0, x1 = np.zeros(3), np.array([0.3, 0.4, 1.2])
    Q = np.eye(3)
    args = (x0, x1, Q, Q, 0.7, 0.2, 3.3)
    ours, theirs = sk.HelicalBucklingBC(*args), elastica.HelicalBucklingBC(*args, _system=None)
    for name in (
        "final_start_position",
        "final_end_position",
        "ang_vel",
        "shrink_vel",
        "final_start_directors",
        "final_end_directors",
    ):
        np.testing.assert_allclose(getattr(ours, name), getattr(theirs, name), rtol=0, atol=1e-15)


def test_bad_twisting_time_is_refused():
    with pytest.raises(ValueError, match="twisting_time"):
        sk.HelicalBucklingBC(np.zeros(3), np.ones(3), np.eye(3), np.eye(3), 0.0, 0.1, 1)
