"""DeepKoopman.widen: widening the latent features of a trained state-inclusive model keeps its
function (rollouts and losses) and leaves the new features trainable."""

import numpy as np
import pytest

from helpers import deep as H  # shared builders


@pytest.fixture(scope="module")
def trained():
    Y, U = H.duffing(12, 40, seed=3)
    model = H.small(
        encoder=[8, 4],
        decoder=[4, 8],
        n_steps=5,
        n_delays=1,
        state_inclusive=True,
        warm_start="edmd",
        activation="elu",
        lr=3e-3,
    )
    model.fit(Y, U, epochs=4, batch_size=64)
    return model, Y, U


def test_widened_model_has_the_same_rollouts_and_losses(trained):
    old, Y, U = trained
    new = old.widen(3, Y, U, scale=0.3)
    assert new.config["encoder"] == [8, 7] and new.config["decoder"] == [7, 8]
    assert new.latent_dim == old.latent_dim + 3
    y0, u_past = Y[:, :2], U[:, :1]
    po = old.simulate(y0, U[:, 1:], u_past=u_past)
    pn = new.simulate(y0, U[:, 1:], u_past=u_past)
    np.testing.assert_allclose(pn, po, rtol=0, atol=1e-12)
    lo, _ = old.loss_and_grad(Y, U)
    ln, gn = new.loss_and_grad(Y, U)
    # No loss sees a latent except through the decoder, which gives the new features zero weight.
    for part in ("reconstruction", "prediction", "metric", "loss"):
        assert ln[part] == pytest.approx(lo[part], rel=1e-12)
    # The new rows of K, B, c predict the new features one step ahead along the data.
    assert new.widen_info_["one_step_residual_rms"] < 0.1 * new.widen_info_["phi_new_std"]
    # The decoder sees the new features with zero weights, yet gets a gradient there: trainable.
    assert not new.get_weights()["decoder.0.weight"][:, 4:].any()
    assert np.abs(gn["decoder.0.weight"][:, 4:]).max() > 0
    # The old latent dynamics are untouched: no coupling from the new features into them.
    K = new.get_weights()["K"]
    assert not K[: old.latent_dim, old.latent_dim :].any()
    np.testing.assert_array_equal(K[: old.latent_dim, : old.latent_dim], old.get_weights()["K"])


def test_widen_refuses_a_model_without_a_state_inclusive_residual():
    Y, U = H.duffing(4, 20, seed=4)
    thesis = H.small()
    thesis.fit(Y, U, epochs=1)
    with pytest.raises(ValueError, match="state-inclusive"):
        thesis.widen(2, Y, U, scale=0.3)


def test_widened_model_keeps_the_options_and_checks_its_arguments(trained):
    old, Y, U = trained
    new = old.widen(2, list(Y), [np.vstack([u, u[-1:]]) for u in U], scale=0.3)  # either layout
    same = {k: v for k, v in old.config.items() if k not in ("encoder", "decoder", "warm_start")}
    assert {k: new.config[k] for k in same} == same
    assert new.config["warm_start"] is None and new.epochs_done == 0 and new.history_ == []
    np.testing.assert_array_equal(new.y_scaler.half_range, old.y_scaler.half_range)
    with pytest.raises(ValueError, match="n_new"):
        old.widen(0, Y, U)
    with pytest.raises(ValueError, match="scale"):
        old.widen(2, Y, U, scale=-1.0)
    with pytest.raises(ValueError, match=r"U\[0\]: expected 40 rows"):
        old.widen(2, Y, U[:, :-3])
