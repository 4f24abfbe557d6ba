"""The trajectory layouts of DeepKoopman (docs/trajectory_data.md): T inputs for T+1 outputs, or
T+1 inputs with the last one unused; the lengths decide and both give the same fit."""

import numpy as np
import pytest

from helpers import deep as _helpers  # shared builders

duffing, small = _helpers.duffing, _helpers.small


def _losses(model):
    """The history without its timings."""
    return [{k: v for k, v in h.items() if k != "seconds"} for h in model.history_]


def _aligned(U, rng):
    """The same inputs with a last row far outside their range: it must change nothing."""
    extra = rng.uniform(5, 9, (U.shape[0], 1, U.shape[2]))
    return np.concatenate([U, extra], axis=1)


@pytest.mark.parametrize(
    "kw",
    [
        dict(),
        dict(n_delays=1, state_inclusive=True, warm_start="edmd", encoder=[8, 4], decoder=[4, 8]),
    ],
)
def test_both_layouts_give_identical_fits(kw):
    rng = np.random.default_rng(5)
    Y, U = duffing(6, 30, seed=11)
    Ua = _aligned(U, rng)
    Yv, Uv = duffing(2, 30, seed=12)
    short = small(**kw).fit(Y, U, epochs=3, batch_size=16, validation=(Yv, Uv))
    long = small(**kw).fit(Y, Ua, epochs=3, batch_size=16, validation=(Yv, _aligned(Uv, rng)))
    assert _losses(short) == _losses(long)
    for k, v in short.get_weights().items():
        np.testing.assert_array_equal(long.get_weights()[k], v, err_msg=k)
    np.testing.assert_array_equal(long.u_scaler.half_range, short.u_scaler.half_range)
    ls, gs = short.loss_and_grad(Y, U)
    ll, gl = short.loss_and_grad(Y, Ua)
    assert ls == ll
    for k in gs:
        np.testing.assert_array_equal(gl[k], gs[k], err_msg=k)


def test_lists_may_mix_layouts_per_trajectory():
    Y, U = duffing(4, 20, seed=13)
    mixed = [U[0], np.vstack([U[1], U[1][-1:]]), U[2], np.vstack([U[3], U[3][:1]])]
    a = small().fit(list(Y), list(U), epochs=2, batch_size=16)
    b = small().fit(list(Y), mixed, epochs=2, batch_size=16)
    assert _losses(a) == _losses(b)


def test_any_other_pairing_raises_naming_the_trajectory():
    Y, U = duffing(3, 20, seed=14)
    m = small()
    with pytest.raises(
        ValueError, match=r"U\[2\]: expected 20 rows .* or 21 .* outputs of Y\[2\], got 22"
    ):
        m.fit(list(Y), [U[0], U[1], np.vstack([U[2], U[2][:2]])], epochs=1)
    with pytest.raises(ValueError, match=r"Y_val_U\[0\]: expected 20 rows .* got 19"):
        m.fit(Y, U, epochs=1, validation=(Y, U[:, 1:]))
