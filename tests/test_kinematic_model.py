"""KinematicModel / KinematicEDMD: exact recovery of kinematically linear data, read-outs,
jacobian, linearisation, protocol, persistence."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from softkoop.kinematic_model import KinematicEDMD, KinematicModel
from softkoop.kinematics import KinematicChains, _base_frame
from softkoop.model_protocol import KoopmanModel, check_model


def _chains():
    return KinematicChains(4, [[0, 1, 2, 3]], [_base_frame([0, 0, 1], [1, 0, 0])], [np.zeros(3)])


def _data(n_traj=5, T=150, seed=0, bilinear=False):
    """Positions of a chain whose kinematic coordinates follow a linear (or bilinear) system."""
    kc = _chains()
    rng = np.random.default_rng(0)  # one system
    n, m = kc.n_coordinates, 2
    A = 0.8 * np.eye(n) + 0.05 * rng.normal(size=(n, n))  # near-normal: small transients
    B = 0.08 * rng.normal(size=(n, m))  # keeps rotations well below pi
    B[2::3] *= 0.05  # lengths change little
    H = 0.05 * rng.normal(size=(m, n, n)) if bilinear else np.zeros((m, n, n))
    rest = np.tile([0.0, 0.0, 0.2], 3)
    rng = np.random.default_rng([1, seed])
    Ys, Us = [], []
    for _ in range(n_traj):
        U = rng.uniform(-1, 1, (T, m))
        q = [rest.copy()]
        for u in U[:-1]:
            e = q[-1] - rest
            q.append(rest + A @ e + B @ u + np.einsum("j,jab,b->a", u, H, e))
        Ys.append(kc.decode(np.array(q)))
        Us.append(U)
    return kc, Ys, Us


def _worst(model, Ys, Us):
    out = 0.0
    for y, u in zip(Ys, Us):
        d = model.n_delays
        pred = model.predict(y[: d + 1], u[:d], u[d:-1])
        out = max(out, float(np.abs(pred - y[d:]).max()))
    return out


@pytest.mark.filterwarnings("ignore::softkoop.edmd.ConditioningWarning")  # EDMD: fixed base
@pytest.mark.parametrize("form", ["linear", "bilinear"])
def test_recovers_kinematically_linear_data_exactly(form):
    kc, Ys, Us = _data(bilinear=form == "bilinear")
    est = KinematicEDMD(kc, form=form, delays=0).fit(Ys, Us)
    mdl = est.model_
    assert isinstance(mdl, KoopmanModel)
    check_model(mdl)
    _, Yt, Ut = _data(n_traj=2, seed=1, bilinear=form == "bilinear")
    assert _worst(mdl, Yt, Ut) < 1e-10
    # the linear read-out is only an approximation of the forward kinematics
    assert _worst(mdl.with_readout("linear"), Yt, Ut) > 1e-6
    # and a linear EDMD on positions does worse than the exact model
    from softkoop.edmd import EDMD

    lin = EDMD(delays=0).fit(Ys, Us).model_
    assert _worst(lin, Yt, Ut) > 1e-6


@pytest.mark.filterwarnings("ignore::softkoop.edmd.ConditioningWarning")  # EDMD: fixed base
def test_bilinear_fit_of_kinematically_linear_data_is_the_linear_model():
    kc, Ys, Us = _data()
    # no delays: with them the delayed q and u make the regression non-unique
    lin = KinematicEDMD(kc, delays=0, alpha=1e-10).fit(Ys, Us).model_
    bil = KinematicEDMD(kc, form="bilinear", delays=0, alpha=1e-10).fit(Ys, Us).model_
    assert np.abs(bil.inner.H).max() < 1e-7  # N = 0 where the data has no bilinear term
    np.testing.assert_allclose(bil.inner.A, lin.inner.A, atol=1e-7)
    np.testing.assert_allclose(bil.inner.B, lin.inner.B, atol=1e-7)
    _, Yt, Ut = _data(n_traj=2, seed=1)
    for y, u in zip(Yt, Ut):
        np.testing.assert_allclose(
            bil.predict(y[:1], u[:0], u[:-1]), lin.predict(y[:1], u[:0], u[:-1]), atol=1e-7
        )


@pytest.mark.parametrize("readout", ["exact", "linear"])
def test_output_jacobian_and_linearize(readout):
    kc, Ys, Us = _data(bilinear=True)
    mdl = KinematicEDMD(kc, form="bilinear", delays=1, readout=readout).fit(Ys, Us).model_
    z = mdl.lift(Ys[0][10:12], Us[0][10:11])
    J = mdl.output_jacobian(z)
    h = 1e-6
    fd = np.column_stack(
        [(mdl.output(z + h * e) - mdl.output(z - h * e)) / (2 * h) for e in np.eye(mdl.n_state)]
    )
    np.testing.assert_allclose(J, fd, atol=1e-7)
    U = mdl.u_scaler.transform(Us[0][11:19])
    Z = [z]
    for u in U:
        Z.append(mdl.step(Z[-1], u))
    Z = np.array(Z)
    lin = mdl.linearize(Z, U)
    Y = mdl.simulate(z, U)
    assert lin.C.shape == (9, mdl.n_outputs, mdl.n_state)
    for k in range(9):
        np.testing.assert_allclose(lin.C[k] @ Z[k] + lin.y0[k], Y[k], atol=1e-12)
        np.testing.assert_allclose(lin.C[k], mdl.output_jacobian(Z[k]), atol=1e-13)
    for k in range(8):
        np.testing.assert_allclose(
            lin.A[k] @ Z[k] + lin.B[k] @ U[k] + lin.c[k], Z[k + 1], atol=1e-12
        )
    Yb = mdl.simulate_batch(np.stack([z, z]), np.stack([U, U]))
    np.testing.assert_allclose(Yb[1], Y, atol=1e-13)


@pytest.mark.parametrize("form", ["linear", "bilinear"])
def test_save_load_and_pickle(tmp_path, form):
    kc, Ys, Us = _data()
    mdl = KinematicEDMD(kc, form=form, delays=1, alpha=1e-8).fit(Ys, Us).model_
    ref = mdl.predict(Ys[0][:2], Us[0][:1], Us[0][1:30])
    mdl.save(tmp_path / "k.npz")
    for other in (KinematicModel.load(tmp_path / "k.npz"), pickle.loads(pickle.dumps(mdl))):
        np.testing.assert_array_equal(other.predict(Ys[0][:2], Us[0][:1], Us[0][1:30]), ref)
        assert other.readout == mdl.readout
    with pytest.raises(ValueError, match="not a softkoop KinematicModel"):
        np.savez(tmp_path / "x.npz", a=np.zeros(1))
        KinematicModel.load(tmp_path / "x.npz")


def test_bad_input():
    kc, Ys, Us = _data(n_traj=1, T=30)
    with pytest.raises(ValueError, match="form"):
        KinematicEDMD(kc, form="deep")
    with pytest.raises(ValueError, match="readout"):
        KinematicEDMD(kc, readout="spline")
    with pytest.raises(ValueError, match="Y: expected 12 columns"):
        KinematicEDMD(kc).fit([y[:, :9] for y in Ys], Us)
    mdl = KinematicEDMD(kc, delays=0).fit(Ys, Us).model_
    with pytest.raises(ValueError, match="y_hist"):
        mdl.lift(np.zeros((2, 12)), np.zeros((0, 2)))
