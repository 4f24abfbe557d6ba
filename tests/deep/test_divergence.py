"""DeepKoopman training detects divergence by growth, not only by non-finite values: a loss grown
beyond divergence_factor times the fit's lowest raises TrainingDiverged naming epoch, batch and
loss, with the model restored to the last complete epoch."""

import numpy as np
import pytest

from softkoop.deep import DeepKoopman, TrainingDiverged

from helpers import deep as _helpers  # shared builders

duffing, small = _helpers.duffing, _helpers.small


@pytest.fixture(scope="module")
def data():
    return duffing(6, 30, seed=21)


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_huge_step_size_raises_instead_of_returning_a_finite_huge_loss(data, schedule):
    Y, U = data
    m = small(lr=1e6, dtype="float64", lr_schedule=schedule)
    with pytest.raises(
        TrainingDiverged,
        match=r"loss \S+ in epoch 1, batch \d+ of \d+ exceeds "
        r"divergence_factor 10000",
    ) as info:
        m.fit(Y, U, epochs=5, batch_size=16)
    assert info.value.epoch == 1 and info.value.batch >= 1
    assert m.epochs_done == 0 and m.history_ == []
    # Restored to the start of the epoch: the initial weights of this seed.
    fresh = small(lr=1e6, dtype="float64", lr_schedule=schedule).build(2, 1).get_weights()
    for k, v in m.get_weights().items():
        np.testing.assert_array_equal(v, fresh[k], err_msg=k)


def test_without_the_growth_check_the_same_run_ends_finite_and_huge(data):
    """What the check exists for: the divergence stays finite, so only growth reveals it."""
    Y, U = data
    m = small(lr=1e6, dtype="float64", divergence_factor=None).fit(Y, U, epochs=5, batch_size=16)
    losses = [h["loss"] for h in m.history_]
    assert np.isfinite(losses).all()
    assert min(losses) > 1e10  # against O(1) for data scaled to [-1, 1]: a silent failure


def test_growth_after_good_epochs_restores_the_last_good_epoch(data, tmp_path):
    Y, U = data
    ck = tmp_path / "good.npz"
    m = small(lr=1e-3).fit(Y, U, epochs=2, batch_size=16, checkpoint=ck)
    good = m.get_weights()
    m.set_training_options(lr=1e6)
    with pytest.raises(TrainingDiverged, match="epoch 3, batch") as info:
        m.fit(Y, U, epochs=6, batch_size=16, keep_weights=True, checkpoint=ck)
    assert info.value.epoch == 3
    assert m.epochs_done == 2 and len(m.history_) == 2
    for k, v in m.get_weights().items():
        np.testing.assert_array_equal(v, good[k], err_msg=k)
    assert DeepKoopman.load(ck).epochs_done == 2


def test_a_warm_start_drifting_away_from_edmd_is_not_flagged():
    """Training the EDMD block from an exact warm start raises the loss from near zero by orders
    of magnitude (the reason train_linear_block defaults to False); the floor of the reference
    keeps that from counting as divergence."""
    Y, U = duffing(8, 40, seed=3)
    kw = dict(
        encoder=[8, 4],
        decoder=[4, 8],
        n_steps=5,
        n_delays=1,
        state_inclusive=True,
        warm_start="edmd",
        train_linear_block=True,
        activation="elu",
        lr=1e-4,
    )
    start = small(**kw).fit(Y, U, epochs=0)
    initial = start.loss_and_grad(Y, U)[0]["loss"]
    m = small(**kw).fit(Y, U, epochs=3, batch_size=32)
    assert m.epochs_done == 3
    worst = max(h["loss"] for h in m.history_)
    assert worst > 1e4 * initial, (worst, initial)  # grown more than the factor, not flagged


def test_divergence_factor_is_checked_and_can_change_between_stages(data):
    with pytest.raises(ValueError, match="divergence_factor: must be >= 1"):
        small(divergence_factor=0.5)
    with pytest.raises(ValueError, match="divergence_factor"):
        small(divergence_factor=-1.0)
    Y, U = data
    m = small(divergence_factor=1e3).fit(Y, U, epochs=1, batch_size=16)
    assert m.config["divergence_factor"] == 1e3
    m.set_training_options(divergence_factor=None)
    assert m.config["divergence_factor"] == 0.0
    with pytest.raises(ValueError, match="divergence_factor: must be >= 1"):
        m.set_training_options(divergence_factor=0.1)
