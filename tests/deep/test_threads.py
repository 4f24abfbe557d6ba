"""Two threads on a wide network (the layer split of the C++ trainer, used when a layer has at
least 512 units, as in the thesis grid network): losses, gradients and trained weights equal
one thread's bitwise, float64 and float32, plain and state-inclusive networks."""

import numpy as np
import pytest

from helpers import deep as _helpers  # noqa: E402  (shared builders)

small = _helpers.small


def wide_data(seed=0, n_traj=3, T=24, p=23, m=3):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T + 1)
    Y = np.sin(
        2
        * np.pi
        * (
            t[None, :, None] * rng.uniform(0.5, 2, (n_traj, 1, p))
            + rng.uniform(0, 1, (n_traj, 1, p))
        )
    )
    U = rng.uniform(-1, 1, (n_traj, T, m))
    return Y, U


@pytest.mark.parametrize(
    "dtype,state_inclusive", [("float64", False), ("float32", False), ("float64", True)]
)
def test_two_threads_equal_one_thread_on_a_wide_network(dtype, state_inclusive):
    Y, U = wide_data()
    kw = dict(
        encoder=[520, 40],
        decoder=[40, 520],
        n_steps=2,
        activation="elu",
        dtype=dtype,
        lr=1e-3,
        state_inclusive=state_inclusive,
    )
    one = small(threads=1, **kw).build(23, 3)
    two = small(threads=2, **kw).build(23, 3)
    assert two._net.threads == 2
    la, ga = one.loss_and_grad(Y, U)
    lb, gb = two.loss_and_grad(Y, U)
    assert la == lb
    assert ga.keys() == gb.keys()
    for k in ga:
        assert np.array_equal(ga[k], gb[k]), k
    one.fit(Y, U, epochs=2, batch_size=32)
    two.fit(Y, U, epochs=2, batch_size=32)
    wa, wb = one.get_weights(), two.get_weights()
    assert any(
        not np.array_equal(wa[k], w0)
        for k, w0 in small(threads=1, **kw).build(23, 3).get_weights().items()
    )
    for k in wa:
        assert np.array_equal(wa[k], wb[k]), k
    assert [h["loss"] for h in one.history_] == [h["loss"] for h in two.history_]
