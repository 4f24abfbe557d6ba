"""Rod arrays a script edits (before or after finalize) and fields the engine derives act
exactly as under pyelastica 1.0.0: the same script runs under both imports and the recorded
callback data must agree to 1e-9 m (radii and strains to 1e-12 relative)."""

import importlib
import warnings

import numpy as np
import pytest

from helpers.elastica_scripts import simulator_class

elastica = pytest.importorskip("elastica")

BACKENDS = ("elastica", "softkoop.elastica")
N_ELEM = 12
DT = 2e-5
RECORDED = (
    "position_collection",
    "director_collection",
    "radius",
    "lengths",
    "sigma",
    "kappa",
    "dilatation",
)


def _cantilever(ea, before=None, after=None, n_steps=600, forcing=None, at_finalize=None):
    """Clamped rod under gravity and an end pull; ``before(rod)`` edits it before finalize,
    ``at_finalize(rod)`` runs right after finalize, ``after(rod)`` after a third of the steps.
    Returns what a callback sampling every 50 steps would record, as arrays."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping")

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        N_ELEM,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.5,
        0.01,
        1100.0,
        youngs_modulus=2e6,
        shear_modulus=7e5,
    )
    sim.append(rod)
    if before is not None:
        before(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    sim.add_forcing_to(rod).using(
        ea.EndpointForces, np.zeros(3), np.array([2.0, 0.0, 0.5]), ramp_up_time=2e-3
    )
    if forcing is not None:
        sim.add_forcing_to(rod).using(forcing(ea))
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.5, time_step=DT)
    sim.finalize()
    if at_finalize is not None:
        at_finalize(rod)
    store: dict = {}

    def record():  # what a callback sampling every 50 steps reads
        for name in RECORDED:
            store.setdefault(name, []).append(getattr(rod, name).copy())

    record()
    stepper = ea.PositionVerlet()
    t = np.float64(0.0)
    for k in range(n_steps):
        if after is not None and k == n_steps // 3:
            after(rod)
        t = stepper.step(sim, t, DT)
        if (k + 1) % 50 == 0:
            record()
    return {name: np.asarray(v) for name, v in store.items()}


_PLAIN: list = []


def _plain():
    """softkoop's run of the unedited script (to show that an edit changes the motion)."""
    if not _PLAIN:
        _PLAIN.append(_both()[1])
    return _PLAIN[0]


def _both(**kw):
    out = []
    for name in BACKENDS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out.append(_cantilever(importlib.import_module(name), **kw))
    return out


def _assert_agree(ref, got):
    assert ref.keys() == got.keys()
    for name in ("position_collection", "director_collection"):
        assert ref[name].shape == got[name].shape
        np.testing.assert_allclose(got[name], ref[name], rtol=0, atol=1e-9, err_msg=name)
    for name in ("radius", "lengths", "dilatation"):
        np.testing.assert_allclose(got[name], ref[name], rtol=1e-12, atol=0, err_msg=name)
    for name in ("sigma", "kappa"):
        scale = np.max(np.abs(ref[name]))
        np.testing.assert_allclose(
            got[name], ref[name], rtol=0, atol=1e-9 * scale + 1e-15, err_msg=name
        )


def _square_section(rod):
    """The upstream examples' square cross-section adjustment: inertia and stiffness of a
    square of the same area, written into the rod arrays before finalize."""
    side = np.sqrt(np.pi) * rod.radius
    area = side**2
    inertia = side**4 / 12.0
    rod.mass_second_moment_of_inertia[0, 0] = inertia * rod.density * rod.rest_lengths
    rod.mass_second_moment_of_inertia[1, 1] = inertia * rod.density * rod.rest_lengths
    rod.mass_second_moment_of_inertia[2, 2] = 2 * inertia * rod.density * rod.rest_lengths
    rod.inv_mass_second_moment_of_inertia[...] = 0.0
    for i in range(3):
        rod.inv_mass_second_moment_of_inertia[i, i] = 1.0 / rod.mass_second_moment_of_inertia[i, i]
    rod.shear_matrix[2, 2] = 2e6 * area
    rod.bend_matrix[0, 0] *= 1.3
    rod.bend_matrix[1, 1] *= 0.8


def test_square_cross_section_edits_before_finalize_act():
    ref, got = _both(before=_square_section)
    _assert_agree(ref, got)
    plain = _plain()
    # the edits matter: without them the motion differs by far more than the tolerance
    assert np.max(np.abs(plain["position_collection"] - got["position_collection"])) > 1e-6


def test_mass_rest_length_and_position_edits_before_finalize_act():
    def edit(rod):
        rod.mass[1:-1] *= 1.2
        rod.mass[-1] *= 2.0
        rod.rest_lengths[...] *= 0.98  # prestretched
        rod.rest_voronoi_lengths[3] *= 1.05
        rod.position_collection[2, 1:] += 1e-3 * np.arange(1, N_ELEM + 1) ** 2 / N_ELEM**2
        rod.velocity_collection[1, 1:] = 0.05

    ref, got = _both(before=edit)
    _assert_agree(ref, got)


def test_density_and_radius_edits_have_no_effect_as_in_pyelastica():
    def edit(rod):
        rod.density[...] *= 3.0
        rod.radius[...] *= 2.0

    (ref, got), plain = _both(before=edit), _plain()
    _assert_agree(ref, got)
    np.testing.assert_allclose(
        got["position_collection"], plain["position_collection"], rtol=0, atol=1e-9
    )


def test_writes_after_finalize_act():
    def edit(rod):
        rod.bend_matrix[...] *= 1.5
        rod.shear_matrix[2, 2] *= 0.7
        rod.mass_second_moment_of_inertia[...] *= 1.2
        rod.inv_mass_second_moment_of_inertia[...] /= 1.3
        rod.mass[...] *= 1.1
        rod.rest_lengths[...] *= 1.01

    ref, got = _both(after=edit)
    _assert_agree(ref, got)
    plain = _plain()
    assert np.max(np.abs(plain["position_collection"] - got["position_collection"])) > 1e-6


def test_off_diagonal_inertia_written_after_finalize_acts():
    def edit(rod):
        rod.mass_second_moment_of_inertia[0, 1] = rod.mass_second_moment_of_inertia[0, 0] * 0.1
        rod.mass_second_moment_of_inertia[1, 0] = rod.mass_second_moment_of_inertia[0, 0] * 0.1

    ref, got = _both(after=edit)
    _assert_agree(ref, got)


def test_radius_follows_volume_and_length_during_the_run():
    ref, got = _both()
    _assert_agree(ref, got)
    r = got["radius"]
    assert np.ptp(r[:, -1]) > 1e-9  # the pulled rod thins: the recorded radius changes


def _radius_reader(ea):
    class ReadRadius(ea.NoForces):
        """A Python forcing that depends on the current radius (drag ∝ r)."""

        def apply_forces(self, system, time=0.0):
            system.external_forces[1, 1:] -= (
                50.0 * system.radius * system.velocity_collection[1, 1:]
            )

    return ReadRadius


def test_python_forcing_reads_the_current_radius():
    ref, got = _both(forcing=_radius_reader, n_steps=300)
    _assert_agree(ref, got)


def test_write_through_a_reference_taken_at_finalize_acts():
    held = {}

    def take(rod):
        held["B"] = rod.bend_matrix  # the live array, written much later

    def edit(rod):
        held["B"][...] *= 1.5

    ref, got = _both(at_finalize=take, after=edit)
    _assert_agree(ref, got)
    assert np.max(np.abs(_plain()["position_collection"] - got["position_collection"])) > 1e-6


def test_write_through_a_reference_taken_before_finalize_has_no_effect():
    held = {}

    def take(rod):
        held["B"] = rod.bend_matrix  # PyElastica's finalize moves the rod into a memory block

    def edit(rod):
        held["B"][...] *= 1.5

    ref, got = _both(before=take, after=edit)
    _assert_agree(ref, got)
    np.testing.assert_allclose(
        got["position_collection"], _plain()["position_collection"], rtol=0, atol=1e-12
    )
