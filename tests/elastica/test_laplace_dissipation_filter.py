"""LaplaceDissipationFilter in the C++ engine against pyelastica 1.0.0: a clamped rod under an
end load, filtered alone and together with an AnalyticalLinearDamper on the same rod."""

import numpy as np
import pytest

pytest.importorskip("elastica")

from helpers.elastica_comparison import assert_same_motion, engine, recorder, run_both, straight_rod  # noqa: E402
from helpers.elastica_scripts import integrate_recorded, simulator_class  # noqa: E402

DT = 1e-4


def _filtered_cantilever(ea, order, with_damper, n_steps=1500):
    """A clamped rod under a ramped end force; ``order`` None: no filter."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping", "CallBacks")

    sim = Sim()
    rod = straight_rod(ea, n=20, length=1.0, radius=0.02)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(
        ea.EndpointForces, np.zeros(3), np.array([0.0, -0.05, 0.02]), ramp_up_time=0.02
    )
    if order is not None:
        sim.dampen(rod).using(ea.LaplaceDissipationFilter, filter_order=order)
    if with_damper:
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=1.0, time_step=DT)
    return integrate_recorded(ea, sim, rod, n_steps, DT, every=100)


@pytest.mark.parametrize("order,with_damper", [(1, False), (3, False), (5, True)])
def test_filtered_cantilever_follows_pyelastica(order, with_damper):
    ref, got = run_both(_filtered_cantilever, order, with_damper)
    assert_same_motion(ref, got)


def test_the_filter_acts():
    sk = engine("softkoop.elastica")
    filtered = _filtered_cantilever(sk, 1, False)
    plain = _filtered_cantilever(sk, None, False)
    assert np.max(np.abs(np.subtract(plain["velocity"][-1], filtered["velocity"][-1]))) > 1e-4


@pytest.mark.parametrize("bad", [0, -2, 2.5, True])
def test_bad_filter_order_is_refused(bad):
    sk = engine("softkoop.elastica")

    Sim = simulator_class(sk, "Damping")

    sim = Sim()
    rod = straight_rod(sk)
    sim.append(rod)
    sim.dampen(rod).using(sk.LaplaceDissipationFilter, filter_order=bad)
    with pytest.raises(ValueError, match="filter order"):
        sim.finalize()


def _twisted_and_filtered(ea, constraints_first, stepper, n_steps=600):
    """HelicalBucklingBC drives the ends from t = 0, so the filter pass PyElastica's finalize
    runs (when Constraints precedes Damping in the bases) acts on non-zero rates."""
    mixins = (ea.Constraints, ea.Damping) if constraints_first else (ea.Damping, ea.Constraints)
    sim = type("Sim", (ea.BaseSystemCollection, *mixins, ea.CallBacks), {})()
    rod = straight_rod(ea, n=20, length=1.0, radius=0.02)
    sim.append(rod)
    sim.constrain(rod).using(
        ea.HelicalBucklingBC,
        constrained_position_idx=(0, -1),
        constrained_director_idx=(0, -1),
        twisting_time=0.03,
        slack=0.05,
        number_of_rotations=1,
    )
    sim.dampen(rod).using(ea.LaplaceDissipationFilter, filter_order=4)
    store = {}
    sim.collect_diagnostics(rod).using(recorder(ea, 50), step_skip=50, store=store)
    sim.finalize()
    ea.integrate(getattr(ea, stepper)(), sim, n_steps * DT, n_steps, progress_bar=False)
    return store


@pytest.mark.parametrize("constraints_first", [True, False])
@pytest.mark.parametrize("stepper", ["PositionVerlet", "PEFRL"])
def test_filter_at_finalize_follows_pyelastica(constraints_first, stepper):
    ref, got = run_both(_twisted_and_filtered, constraints_first, stepper)
    assert_same_motion(ref, got)
