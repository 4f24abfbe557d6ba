"""Staged training: set_training_options changes the loss/optimiser settings of a trained model
without touching what it learned, and fit(keep_weights=True) continues from it (a horizon
curriculum: a short prediction loss first, then whole trajectories)."""

import numpy as np
import pytest

from softkoop.deep import DeepKoopman

from helpers import deep as _helpers  # noqa: E402  (shared builders)

duffing = _helpers.duffing

KW = dict(n_delays=1, seed=0, state_inclusive=True, warm_start="edmd", dtype="float64")


def trained(epochs=2, **kw):
    Y, U = duffing(8, 40, 2)
    args = dict(KW, n_steps=3, lr=1e-3)
    args.update(kw)
    return DeepKoopman([8, 6], [6, 8], **args).fit(Y, U, epochs=epochs), Y, U


def test_new_loss_settings_equal_a_fresh_network_with_the_same_weights():
    model, Y, U = trained()
    before = model.simulate(Y[0, :2], U[0, 1:], u_past=U[0, :1])
    adam_before = model._net.get_adam()
    model.set_training_options(n_steps=7, lambda1=5.0, lambda2=0.1, weight_decay=1e-3)
    assert model.config["n_steps"] == 7 and model.epochs_done == 2
    assert np.array_equal(model.simulate(Y[0, :2], U[0, 1:], u_past=U[0, :1]), before)
    for a, b in zip(model._net.get_adam(), adam_before):
        assert np.array_equal(a, b)
    # The losses are those of a network built with these settings from the start.
    fresh = DeepKoopman(
        [8, 6], [6, 8], **dict(KW, n_steps=7, lambda1=5.0, lambda2=0.1, weight_decay=1e-3)
    )
    fresh.build(Y.shape[2], U.shape[2])
    fresh.set_weights(model.get_weights())
    fresh.y_scaler, fresh.u_scaler = model.y_scaler, model.u_scaler
    (la, ga), (lb, gb) = model.loss_and_grad(Y, U), fresh.loss_and_grad(Y, U)
    for k in la:
        assert la[k] == pytest.approx(lb[k], rel=1e-12, abs=1e-15)
    for k in ga:
        assert np.allclose(ga[k], gb[k], rtol=1e-10, atol=1e-14)
    # ...and differ from the old settings' (the change is not a no-op).
    old = DeepKoopman([8, 6], [6, 8], **dict(KW, n_steps=3))
    old.build(Y.shape[2], U.shape[2])
    old.set_weights(model.get_weights())
    old.y_scaler, old.u_scaler = model.y_scaler, model.u_scaler
    assert abs(old.loss_and_grad(Y, U)[0]["loss"] - la["loss"]) > 1e-6 * la["loss"]


def test_keep_weights_continues_where_training_stopped():
    model, Y, U = trained(epochs=2)
    ref, _, _ = trained(epochs=4)  # the same run without a stop
    model.fit(Y, U, epochs=4, keep_weights=True)
    assert model.epochs_done == 4 and len(model.history_) == 4
    # The same settings and seed: the continued run is the uninterrupted one, bit for bit.
    for k, v in ref.get_weights().items():
        assert np.array_equal(model.get_weights()[k], v), k
    scalers = (model.y_scaler.centre.copy(), model.y_scaler.half_range.copy())
    # Data with other ranges do not refit the scalers (they define the weights' coordinates).
    model.fit(2.0 * Y, U, epochs=5, keep_weights=True)
    assert np.array_equal(model.y_scaler.centre, scalers[0])
    assert np.array_equal(model.y_scaler.half_range, scalers[1])


def test_whole_trajectory_stage_keeps_the_better_of_start_and_stage(tmp_path):
    Y, U = duffing(16, 40, 3)
    Yv, Uv = duffing(4, 40, 4)
    first = DeepKoopman([16, 8], [8, 16], **dict(KW, n_steps=5, lr=1e-4)).fit(
        Y, U, epochs=6, validation=(Yv, Uv), monitor="rollout"
    )
    first.save(tmp_path / "stage1.npz")
    start = first._validation_rollouts(list(Yv), list(Uv))["val_rollout_rmse"]
    T = U.shape[1]
    # A step size far too large: no epoch of the stage beats its start, which is kept. The loss
    # grows by ~50 orders of magnitude, which the growth check would stop; here it is the point.
    bad = DeepKoopman.load(tmp_path / "stage1.npz")
    bad.set_training_options(n_steps=T - 2, lr=0.3, lr_schedule="constant", divergence_factor=None)
    bad.fit(Y, U, epochs=8, validation=(Yv, Uv), monitor="rollout", keep_weights=True)
    assert bad.best_ == {"epoch": 6, "val_rollout_rmse": start}
    assert all(h["val_rollout_rmse"] > start for h in bad.history_[6:])
    assert bad._validation_rollouts(list(Yv), list(Uv))["val_rollout_rmse"] == pytest.approx(
        start, rel=1e-12
    )
    # A modest one on whole trajectories improves the whole-trajectory rollout error.
    good = DeepKoopman.load(tmp_path / "stage1.npz")
    good.set_training_options(n_steps=T - 2, lr=1e-4, lr_schedule="constant")
    good.fit(Y, U, epochs=16, validation=(Yv, Uv), monitor="rollout", keep_weights=True)
    assert good.best_["epoch"] > 6
    assert good.best_["val_rollout_rmse"] < 0.97 * start  # measured: 0.706 -> 0.651


def test_cosine_stage_anneals_over_its_own_epochs():
    model, Y, U = trained(epochs=2)
    seen = []
    model.set_training_options(lr=1e-3, lr_min=1e-5, lr_schedule="cosine")
    orig = model._epoch_lr
    model._epoch_lr = lambda e, n: seen.append((e, n)) or orig(e, n)
    model.fit(Y, U, epochs=5, keep_weights=True)
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert orig(1, 3) == pytest.approx(1e-3)


def test_bad_options_and_calls():
    with pytest.raises(ValueError, match="trained or loaded"):
        DeepKoopman([6, 4], [4, 6]).fit(*duffing(2, 20, 0), epochs=1, keep_weights=True)
    model, Y, U = trained(epochs=1)
    with pytest.raises(ValueError, match="architecture cannot change"):
        model.set_training_options(encoder=[4])
    with pytest.raises(ValueError, match="n_steps"):
        model.set_training_options(n_steps=0)
    with pytest.raises(ValueError, match="lr_min"):
        model.set_training_options(lr=1e-4, lr_min=1e-3)
    with pytest.raises(ValueError, match="lr_schedule"):
        model.set_training_options(lr_schedule="step")
    with pytest.raises(TypeError, match="keep_weights"):
        model.fit(Y, U, epochs=2, keep_weights="yes")
    with pytest.raises(ValueError, match="give one of them"):
        model.fit(Y, U, epochs=2, keep_weights=True, resume="x.npz")
    with pytest.raises(ValueError, match="output channels"):
        model.fit(Y[:, :, :1], U, epochs=2, keep_weights=True)
    with pytest.raises(ValueError, match="train_linear_block"):
        DeepKoopman([6, 4], [4, 6]).set_training_options(train_linear_block=True)
    assert model.config["n_steps"] == 3 and model.epochs_done == 1  # failed calls change nothing


def test_best_epoch_restore_brings_back_that_epochs_adam_state():
    # At this step size the held-out rollout RMSE is best at epoch 5 of 8 (measured), so the
    # restore happens and the state after fit must be epoch 5's, moments included.
    Y, U = duffing(8, 40, 2)
    model = DeepKoopman([8, 6], [6, 8], **dict(KW, n_steps=3, lr=3e-5))
    snaps = {}

    def cb(entry):
        m, v, step = model._net.get_adam()
        snaps[entry["epoch"]] = (
            np.array(model._net.get_parameters()),
            np.array(m),
            np.array(v),
            int(step),
        )

    model.fit(Y[:6], U[:6], epochs=8, validation=(Y[6:], U[6:]), monitor="rollout", callback=cb)
    best = model.best_["epoch"]
    assert 0 < best < 8, "the case no longer restores an earlier epoch: choose another step size"
    theta, m, v, step = snaps[best]
    m_now, v_now, step_now = model._net.get_adam()
    assert np.array_equal(model._net.get_parameters(), theta)
    assert np.array_equal(m_now, m) and np.array_equal(v_now, v) and step_now == step
    assert step_now < snaps[8][3] and model.epochs_done == 8
    # A continued stage starts from that state: it equals a run stopped at the best epoch.
    ref = DeepKoopman([8, 6], [6, 8], **dict(KW, n_steps=3, lr=3e-5))
    ref.fit(Y[:6], U[:6], epochs=best, validation=(Y[6:], U[6:]), monitor="rollout")
    assert ref.best_["epoch"] == best
    for a, b in zip(ref._net.get_adam(), model._net.get_adam()):
        assert np.array_equal(np.asarray(a), np.asarray(b))
