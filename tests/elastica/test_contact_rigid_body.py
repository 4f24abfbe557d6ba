"""Rod contact with fixed rigid bodies against pyelastica 1.0.0: a rod dropped across a
cylinder (with and without friction) and onto a sphere; the recorded callback data must
agree."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts

elastica = pytest.importorskip("elastica")

DT = scripts.DT


_rod_on_cylinder = scripts.rod_on_body


def _run(ea, **kwargs):
    sim, rod, cylinder, n_steps = _rod_on_cylinder(ea, **kwargs)
    store = scripts.record(
        ea,
        sim,
        [rod, cylinder],
        100,
        lambda s: (
            s[0].position_collection.copy(),
            s[1].position_collection.copy(),
            s[0].compute_translational_energy(),
        ),
    )
    scripts.integrate(ea, sim, n_steps, DT)
    return scripts.columns(store)


@pytest.mark.parametrize("sphere,friction", [(False, 0.0), (False, 0.4), (True, 0.4)])
def test_rod_on_fixed_body_matches_pyelastica(sphere, friction):
    xr, cr, er = _run(elastica, friction=friction, sphere=sphere)
    xs, cs, es = _run(sk, friction=friction, sphere=sphere)
    x_free, _, _ = _run(sk, contact=False, sphere=sphere)
    assert np.abs(x_free[-1] - xr[-1]).max() > 1e-2  # the cylinder stopped the rod
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(cs, cr)  # held in place in both
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


def test_friction_acts():
    x0, _, _ = _run(sk, friction=0.0)
    x1, _, _ = _run(sk, friction=0.4)
    assert np.abs(x0[-1] - x1[-1]).max() > 1e-4


def test_contact_class_must_match_the_body():
    sim, rod, cylinder, _ = _rod_on_cylinder(sk, contact=False)
    sim.detect_contact_between(rod, cylinder).using(sk.RodSphereContact, k=1.0, nu=0.0)
    with pytest.raises(TypeError, match="Sphere"):
        sim.finalize()
