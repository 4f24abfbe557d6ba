"""Rod–rod and rod self-contact against pyelastica 1.0.0: two crossing rods thrown at each other,
and a rod curling onto itself; the recorded callback data must agree."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts

elastica = pytest.importorskip("elastica")

DT = scripts.DT


_crossing_rods = scripts.crossing_rods


_curling_rod = scripts.curling_rod


def _run(ea, build, every=100, **kwargs):
    sim, rods, n_steps = build(ea, **kwargs)
    store = scripts.record(
        ea,
        sim,
        list(rods),
        every,
        lambda systems: (
            np.concatenate([r.position_collection for r in systems], axis=1).copy(),
            sum(r.compute_translational_energy() for r in systems),
        ),
    )
    scripts.integrate(ea, sim, n_steps, DT)
    return scripts.columns(store)


@pytest.mark.parametrize(
    "build,kwargs",
    [(_crossing_rods, {}), (_crossing_rods, {"body_first": True}), (_curling_rod, {})],
)
def test_rod_contact_matches_pyelastica(build, kwargs):
    xr, er = _run(elastica, build, **kwargs)
    xs, es = _run(sk, build, **kwargs)
    # The contact acted: without it the rods end up elsewhere.
    x_free, _ = _run(sk, build, contact=False, **kwargs)
    assert np.abs(x_free[-1] - xr[-1]).max() > 1e-3
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


def test_self_contact_needs_the_same_rod_and_rod_rod_two():
    for cls, same, match in (
        (sk.RodSelfContact, False, "identical to the second"),
        (sk.RodRodContact, True, "Systems must be distinct"),
    ):
        sim, (one, two), _ = _crossing_rods(sk, contact=False)
        sim.detect_contact_between(one, one if same else two).using(cls, k=1.0, nu=0.0)
        with pytest.raises(TypeError, match=match):
            sim.finalize()


def test_user_rod_rod_contact_runs_on_the_slow_path():
    """A NoContact subclass between two rods, reading both rods' radius, runs at every stage
    with both rods' current arrays, as under pyelastica."""

    def run(ea):
        class NodeSpring(ea.NoContact):
            def apply_contact(self, system_one, system_two, time=0.0):
                # Push the rods' nearest nodes apart below the sum of their mean radii.
                a, b = system_one.position_collection, system_two.position_collection
                d = a[:, :, None] - b[:, None, :]
                dist = np.linalg.norm(d, axis=0)
                i, j = np.unravel_index(np.argmin(dist), dist.shape)
                gap = system_one.radius.mean() + system_two.radius.mean() - dist[i, j]
                if gap > 0.0:
                    f = 2e3 * gap * d[:, i, j] / dist[i, j]
                    system_one.external_forces[:, i] += f
                    system_two.external_forces[:, j] -= f

        sim, rods, n = _crossing_rods(ea, n_steps=1500, contact=False)
        sim.detect_contact_between(*rods).using(NodeSpring)
        store = scripts.record(
            ea,
            sim,
            list(rods),
            100,
            lambda s: np.concatenate([r.position_collection for r in s], axis=1).copy(),
        )
        scripts.integrate(ea, sim, n, DT)
        return np.array(store)

    xr = run(elastica)
    x_free, _ = _run(sk, _crossing_rods, contact=False, n_steps=1500)
    with pytest.warns(sk.SlowPathWarning, match="NodeSpring"):
        xs = run(sk)
    assert np.abs(x_free[-1] - xr[-1]).max() > 1e-3  # the spring acted
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
