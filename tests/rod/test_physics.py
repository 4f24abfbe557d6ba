"""Analytic checks of the rod engine: beam theory by mesh refinement, axial stretch, energy,
grid statics and symmetry."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop._core import rod as core

SAG_BEAM = 3.370e-3  # qL⁴/(8EI), docs/theory/rod.md §10 [m]
F1_BEAM = 10.67  # 1.8751² sqrt(EI/(ρA L⁴))/(2π) [Hz]


def _cantilever(n_e, **kw):
    c = rod.cantilever(n_elements=n_e, **kw)
    dt = min(4e-7, 0.95 * c.stable_dt())
    return c.with_overrides(dt=dt, sample_dt=dt * round(1e-3 / dt))


@pytest.fixture(scope="module")
def sag_table():
    """Static tip sag at n_e = 10, 20 (critically damped to rest over 0.15 s)."""
    out = {}
    for n_e in (10, 20):
        c = _cantilever(n_e, damping="uniform", damping_constant=140.0)
        res = c.simulate(np.zeros((150, 0)))
        out[n_e] = -res.tracking[-1, -1, 2]
        assert abs(res.tracking[-1, -1, 2] - res.tracking[-5, -1, 2]) < 1e-4 * out[n_e]  # at rest
    return out


def test_cantilever_static_sag_converges_to_beam_theory(sag_table):
    s10, s20 = sag_table[10], sag_table[20]
    # n_e = 20: PyElastica 1.0.0 settles at ≈ 3.04 mm (0.90 of beam theory, docs/theory/rod.md §10)
    assert s20 == pytest.approx(3.04e-3, rel=0.01)
    assert s10 < s20 < SAG_BEAM  # monotone from below
    # first-order convergence: Richardson extrapolation lands within 1% of beam theory
    extrapolated = 2 * s20 - s10
    assert extrapolated == pytest.approx(SAG_BEAM, rel=0.01)
    assert (SAG_BEAM - s20) / (SAG_BEAM - s10) == pytest.approx(0.5, abs=0.06)


def _first_frequency(model, seconds=0.2):
    res = model.simulate(np.zeros((int(round(seconds / model.sample_dt)), 0)))
    z = res.tracking[:, -1, 2]
    zc = z - 0.5 * (z.max() + z.min())
    i = np.where((zc[:-1] < 0) & (zc[1:] >= 0))[0]
    tc = res.t[i] - zc[i] * (res.t[i + 1] - res.t[i]) / (zc[i + 1] - zc[i])
    return 1.0 / np.mean(np.diff(tc)), z


def test_cantilever_first_frequency_converges():
    f = {}
    for n_e in (10, 20):
        c = _cantilever(n_e)
        c = c.with_overrides(sample_dt=c.dt * round(1e-4 / c.dt))
        f[n_e], z = _first_frequency(c)
        # released from straight and undamped: tip swings between ~0 and ~2x the static sag
        assert z.max() == pytest.approx(0.0, abs=2e-4)
    assert f[10] > f[20] > F1_BEAM
    assert 2 * f[20] - f[10] == pytest.approx(F1_BEAM, rel=0.01)


def test_axial_stretch_matches_FL_over_EA():
    E, r, L, F = 1e7, 0.05, 1.0, 50.0
    s = core.RodSystem()
    s.add_straight_rod(
        10,
        np.zeros(3),
        np.array([1.0, 0, 0]),
        np.array([0, 0, 1.0]),
        L,
        r,
        1000.0,
        youngs_modulus=E,
        shear_modulus=E / 3,
    )
    s.add_one_end_fixed(0)
    s.add_endpoint_forces(0, np.zeros(3), np.array([F, 0, 0]), 0.02)
    s.add_damper(0, "uniform", 1e-4, 300.0)
    s.finalize()
    s.step(1e-4, 4000)
    delta = s.position(0)[-1, 0] - L
    EA = E * np.pi * r**2
    # discrete Cosserat equilibrium: EA(e − 1)/e = F (the stress is divided by the dilatation)
    assert delta == pytest.approx(L * (F / EA) / (1 - F / EA), rel=1e-6)
    assert delta == pytest.approx(F * L / EA, rel=2 * F / EA)
    assert np.abs(s.velocity(0)).max() < 1e-7


def _total_energy(s):
    e = s.rod_data(0)["energy"]
    return e["translational"] + e["rotational"] + e["bending"] + e["shear"]


def test_undamped_free_rod_energy_is_bounded_without_drift():
    s = core.RodSystem()
    n = 10
    s.add_straight_rod(
        n,
        np.zeros(3),
        np.array([1.0, 0, 0]),
        np.array([0, 0, 1.0]),
        1.0,
        0.05,
        1000.0,
        youngs_modulus=1e7,
        shear_modulus=1e7 / 3,
    )
    s.finalize()
    x = np.linspace(0, 1, n + 1)
    s.velocity(0)[:, 2] = 0.5 * np.sin(np.pi * x)  # bending
    s.velocity(0)[:, 0] = 0.05 * np.cos(np.pi * x)  # stretching
    s.omega(0)[:, 2] = 0.3  # twist
    s.step(1e-4, 1)
    energies = []
    for _ in range(200):
        s.step(1e-4, 50)
        energies.append(_total_energy(s))
    E = np.array(energies)
    E0 = E[:20].mean()
    assert np.ptp(E) / E0 < 2e-2  # bounded oscillation (energy evaluated at half steps)
    drift = abs(E[-20:].mean() - E0) / E0
    assert drift < 2e-3, f"secular drift {drift:.3g}"


def test_grid_at_rest_under_zero_input_stays_at_rest():
    g = rod.grid(2)
    res = g.simulate(np.zeros((10, g.n_inputs)), record=("positions",))
    np.testing.assert_allclose(res.positions[-1], res.positions[0], atol=1e-12)


def _mirror_partner(geometry, n_nodes):
    """(rod, node) -> (rod, node) of the mirror image about the vertical mid-plane x = W/2.

    Built from rod identity (junction indices), not from positions: rod ends coincide at
    junctions, so matching by position would be ambiguous."""
    m = geometry["m"]
    rods = [tuple(map(tuple, r["junctions"])) for r in geometry["rods"]]
    index = {ends: k for k, ends in enumerate(rods)}
    partner = np.zeros((len(rods), n_nodes, 2), dtype=int)
    for k, (ja, jb) in enumerate(rods):
        ma, mb = (m - ja[0], ja[1]), (m - jb[0], jb[1])
        if (ma, mb) in index:
            partner[k, :, 0], partner[k, :, 1] = index[(ma, mb)], np.arange(n_nodes)
        else:  # a horizontal rod maps onto one running the other way
            partner[k, :, 0], partner[k, :, 1] = index[(mb, ma)], np.arange(n_nodes)[::-1]
    return partner


def test_grid_uniform_load_is_mirror_symmetric():
    g = rod.grid(2)
    res = g.simulate(np.ones((15, g.n_inputs)), record=("positions",))
    rest, final = res.positions[0], res.positions[-1]  # (n_rods, n_nodes, 3)
    W = g.geometry["edge_length"] * g.geometry["m"]
    p = _mirror_partner(g.geometry, g.n_nodes)
    np.testing.assert_allclose(
        rest[p[..., 0], p[..., 1]], rest * [-1, 1, 1] + [W, 0, 0], atol=1e-14
    )
    disp = final - rest
    mirrored = disp[p[..., 0], p[..., 1]]
    assert np.abs(disp[..., 1]).max() > 1e-3  # the load deflects the grid out of plane
    np.testing.assert_allclose(mirrored[..., 1], disp[..., 1], atol=1e-10)
    np.testing.assert_allclose(mirrored[..., 0], -disp[..., 0], atol=1e-10)
    np.testing.assert_allclose(mirrored[..., 2], disp[..., 2], atol=1e-10)
    ends = np.zeros(rest.shape[:2], dtype=bool)
    ends[:, [0, -1]] = True
    bottom = (np.abs(rest[..., 2]) < 1e-12) & ends  # clamped bottom junctions do not move
    assert bottom.sum() == 2 * 2 + 3  # ends of the 2 bottom rods + bases of 3 columns
    np.testing.assert_allclose(disp[bottom], 0.0, atol=1e-14)


def test_stable_dt_includes_joint_stiffness():
    soft = rod.grid(2, joint_k=1.0, joint_kt=1e-3)
    stiff = rod.grid(2, joint_k=1e8)
    assert stiff.stable_dt() < soft.stable_dt()
    # ω² ≈ 2k/m_node per joint dominates for a very stiff joint; at the centre junction of a
    # 2x2 grid each of the 4 rod ends carries 3 joints (every pair is joined)
    m_node = 1000 * np.pi * 0.05**2 * 0.05 / 2
    assert stiff.stable_dt() == pytest.approx(1 / np.sqrt(3 * 2e8 / m_node), rel=0.1)


def test_legacy_per_length_damping_rate_is_nu_over_rho_A():
    """theory/rod.md §4.2: a uniformly translating free rod decays at rate ν/(ρA) under the legacy model."""
    nu, rho, r = 10.0, 1000.0, 0.05
    s = core.RodSystem()
    s.add_straight_rod(
        10,
        np.zeros(3),
        np.array([1.0, 0, 0]),
        np.array([0, 0, 1.0]),
        1.0,
        r,
        rho,
        youngs_modulus=1e7,
        shear_modulus=1e7 / 3,
    )
    s.set_legacy_damping(0, nu)
    s.finalize()
    s.velocity(0)[:, 1] = 1.0
    dt, n = 1e-4, 5000
    s.step(dt, n)
    rate = nu / (rho * np.pi * r**2)  # 1.2732 1/s
    np.testing.assert_allclose(s.velocity(0)[:, 1], np.exp(-rate * n * dt), rtol=1e-3)
    np.testing.assert_allclose(
        s.velocity(0)[:, 1], s.velocity(0)[0, 1], rtol=1e-12
    )  # stays uniform
