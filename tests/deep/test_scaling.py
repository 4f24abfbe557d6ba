"""output_scaling="shared": one half-range for all non-constant output channels (the losses then
weight every channel's error in physical units alike), and the EDMD warm start carried into
those coordinates exactly."""

import numpy as np
import pytest

from softkoop.deep import DeepKoopman
from softkoop.edmd import EDMD

from helpers import deep as _helpers  # noqa: E402  (shared builders)


def data(n, T, seed):
    """Duffing outputs (x, x') with x' shrunk 20× and a constant third channel, so the
    channels' ranges differ widely, as the arm's tracking points do."""
    Y, U = _helpers.duffing(n, T, seed)
    Y = np.concatenate([Y[..., :1], Y[..., 1:] / 20.0, np.full(Y.shape[:2] + (1,), 0.3)], axis=2)
    return Y, U


def test_one_half_range_for_the_varying_channels():
    Y, U = data(6, 40, 0)
    model = DeepKoopman(
        [8, 6], [6, 8], n_steps=2, n_delays=1, state_inclusive=True, output_scaling="shared"
    ).fit(Y, U, epochs=0)
    flat = Y.reshape(-1, 3)
    lo, hi = flat.min(0), flat.max(0)
    assert np.array_equal(model.y_scaler.centre, (hi + lo) / 2)
    assert np.array_equal(model.y_scaler.half_range, [(hi[0] - lo[0]) / 2] * 2 + [1.0])
    assert model.y_scaler.constant.tolist() == [False, False, True]
    per_channel = DeepKoopman([8, 6], [6, 8], n_steps=2, n_delays=1, state_inclusive=True).fit(
        Y, U, epochs=0
    )
    assert per_channel.y_scaler.half_range[1] < 0.2 * per_channel.y_scaler.half_range[0]


@pytest.mark.parametrize("d", [1, 2])
def test_warm_start_in_shared_coordinates_reproduces_edmd(d):
    Y, U = data(12, 60, 0)
    Yte, Ute = data(3, 60, 1)
    model = DeepKoopman(
        [8, 6],
        [6, 8],
        n_steps=3,
        n_delays=d,
        dtype="float64",
        seed=0,
        state_inclusive=True,
        warm_start="edmd",
        output_scaling="shared",
    ).fit(Y, U, epochs=0)
    assert model.warm_start_info_["shift_rows_exact"]
    U_pad = [np.vstack([u, u[-1:]]) for u in U]
    edmd = EDMD(delays=d, degree=1).fit(list(Y), U_pad).model_
    tol = {1: 1e-9, 2: 1e-7}[d]  # as the per-channel warm-start test (test_inclusive.py)
    for y, u in zip(Yte, Ute):
        ref = edmd.y_scaler.inverse_transform(
            edmd.simulate(edmd.lift_history(y[: d + 1], u[:d]), edmd.u_scaler.transform(u[d:]))
        )
        scale = np.abs(ref).max()
        for out in ("decoder", "linear"):
            pred = model.simulate(y[: d + 1], u[d:], output=out, u_past=u[:d])
            assert np.abs(pred - ref).max() <= tol * scale, out


@pytest.mark.parametrize("scaling", ["shared", "channel"])
def test_losses_weight_channels_by_physical_error(scaling):
    """A residual r that is a constant offset makes every decoded sample wrong by r (scaled):
    the reconstruction loss is mean(r²). With one half-range h that is the physical mean
    squared error over h²; per-channel scaling weights the small-range channel more."""
    Y, U = data(4, 30, 2)
    model = DeepKoopman(
        [8, 6],
        [6, 8],
        n_steps=1,
        n_delays=0,
        dtype="float64",
        seed=0,
        state_inclusive=True,
        output_scaling=scaling,
    ).fit(Y, U, epochs=0)
    w = model.get_weights()
    last = max(
        (k for k in w if k.startswith("decoder.") and k.endswith(".weight")),
        key=lambda k: int(k.split(".")[1]),
    )
    w[last] = np.zeros_like(w[last])
    w[last[:-6] + "bias"] = np.array([0.02, -0.03, 0.0])  # the constant channel stays exact
    model.set_weights(w)
    losses, _ = model.loss_and_grad(Y, U)
    err = np.stack([model.simulate(y[0], u)[0] - y[0] for y, u in zip(Y, U)])  # physical, step 0
    h = model.y_scaler.half_range[0]
    physical = np.mean(err**2) / h**2
    if scaling == "shared":
        assert losses["reconstruction"] == pytest.approx(physical, rel=1e-10)
    else:
        assert losses["reconstruction"] > 2 * physical  # 3.2× here: channel 1 counts (h0/h1)² more


def test_saved_and_bad_option():
    Y, U = data(4, 30, 3)
    model = DeepKoopman(
        [6, 4],
        None,
        n_steps=2,
        n_delays=1,
        state_inclusive=True,
        warm_start="edmd",
        output_scaling="shared",
    ).fit(Y, U, epochs=1)
    assert model.config["output_scaling"] == "shared"
    assert "output_scaling" not in DeepKoopman().config  # default: files as before
    with pytest.raises(ValueError, match="output_scaling"):
        DeepKoopman(output_scaling="global")
