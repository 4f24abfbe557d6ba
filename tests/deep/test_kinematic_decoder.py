"""DeepKoopman's kinematic decoder: the C++ forward kinematics and its gradient against
softkoop.kinematics (values and analytic Jacobian) and central differences, the network's
loss gradient through the head, the protocol model's output Jacobian, persistence and bad
input."""

import pickle

import numpy as np
import pytest

from helpers import deep as _helpers  # noqa: E402  (shared builders)
from softkoop import _core
from softkoop.deep import DeepKoopman
from softkoop.deep._kinematic import forward_kinematics
from softkoop.kinematics import KinematicChains
from softkoop.model_protocol import check_model

central_difference = _helpers.central_difference


def rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def two_chains():
    """Two chains (one clamped, one with a free base) and a loose point: 8 points."""
    return KinematicChains(
        8, [[0, 1, 2, 3], [4, 6, 5]], np.stack([rotation(1), rotation(2)]), [np.ones(3), None]
    )


def random_q(chains, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.8, 0.8, (n, chains.n_coordinates))
    lengths = [
        off + 3 * i + 2
        for c, (_, off) in zip(chains.chains, chains._layout)
        for i in range(len(c) - 1)
    ]
    q[:, lengths] = rng.uniform(0.05, 0.3, (n, len(lengths)))
    q[0, :2] = 1e-6  # a segment inside the small-angle series
    return q


def test_forward_kinematics_matches_numpy_values_jacobian_and_differences():
    chains = two_chains()
    fk = forward_kinematics(chains)
    assert (fk.n_coordinates, fk.n_outputs) == (chains.n_coordinates, 24)
    Q = random_q(chains, 6, 0)
    Y, J = chains.decode(Q, jacobian=True)
    np.testing.assert_allclose(fk.forward(Q), Y, rtol=1e-13, atol=1e-14)
    G = np.random.default_rng(1).standard_normal(Y.shape)
    np.testing.assert_allclose(
        fk.backward(Q, G), np.einsum("spq,sp->sq", J, G), rtol=1e-11, atol=1e-13
    )
    h = 1e-6
    fd = np.stack(
        [
            ((fk.forward(Q + h * e) - fk.forward(Q - h * e)) * G).sum(axis=1) / (2 * h)
            for e in np.eye(chains.n_coordinates)
        ],
        axis=1,
    )
    np.testing.assert_allclose(fk.backward(Q, G), fd, rtol=1e-6, atol=1e-8)


def test_forward_kinematics_bad_input():
    with pytest.raises(ValueError, match="base_frames"):
        _core.deep.ForwardKinematics(3, [[0, 1, 2]], np.ones((1, 3, 3)), [None])
    with pytest.raises(ValueError, match="chains"):
        _core.deep.ForwardKinematics(3, [[0]], np.eye(3)[None], [None])
    fk = forward_kinematics(two_chains())
    with pytest.raises(ValueError, match="Q"):
        fk.forward(np.zeros((2, fk.n_coordinates + 1)))


def arm_data(n_traj=6, T=30, seed=0):
    """A clamped 4-point chain (p = 12) whose bending follows a forced linear system."""
    chains = KinematicChains(4, [[0, 1, 2, 3]], np.eye(3)[None], [np.zeros(3)])
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(-1, 1, (n_traj, T // 5 + 1, 2)), 5, axis=1)[:, :T]
    Y = np.empty((n_traj, T + 1, 12))
    for b in range(n_traj):
        s = np.zeros(6)
        for t in range(T + 1):
            q = np.zeros(9)
            q[[0, 1, 3, 4, 6, 7]] = s
            q[[2, 5, 8]] = 0.2 + 0.01 * s[:3]
            Y[b, t] = chains.decode(q)
            if t < T:
                s = 0.9 * s + 0.1 * np.tile(U[b, t], 3) + 0.05 * np.roll(s, 1) * U[b, t, 0]
    return chains, Y, U


@pytest.mark.parametrize(
    "residual,n_delays,dynamics", [(False, 0, "linear"), (True, 1, "bilinear")]
)
def test_network_gradient_through_the_head_matches_central_differences(
    residual, n_delays, dynamics
):
    chains, Y, U = arm_data(2, 8)
    model = DeepKoopman(
        [6, 4],
        [4, 5],
        n_steps=2,
        n_delays=n_delays,
        activation="tanh",
        dynamics=dynamics,
        kinematics=chains,
        kinematic_residual=residual,
        seed=4,
    )
    model.fit(Y, U, epochs=1, batch_size=4)  # fits the scalers (and moves off H = 0, r = 0)
    _, grads = model.loss_and_grad(Y, U)
    for name, g in grads.items():
        for idx in np.ndindex(g.shape):
            fd = central_difference(model, Y, U, name, idx)
            assert abs(fd - g[idx]) <= 1e-6 * max(abs(fd), 1e-3), (name, idx, fd, g[idx])


def untrained(residual=True, **kw):
    """A small kinematic-decoder network on 10 arm runs, with its chains and data."""
    chains, Y, U = arm_data(10, 40, seed=2)
    net = DeepKoopman(
        [24, 8],
        [8, 24],
        n_steps=5,
        activation="tanh",
        kinematics=chains,
        kinematic_residual=residual,
        lr=3e-3,
        seed=0,
        **kw,
    )
    return net, chains, Y, U


def trained(residual=True, **kw):
    net, chains, Y, U = untrained(residual, **kw)
    net.fit(Y[:8], U[:8], epochs=20, batch_size=64)
    return net, chains, Y, U


def test_decoded_positions_are_the_forward_kinematics_and_the_protocol_model_agrees():
    net, chains, Y, U = trained(residual=False, dynamics="bilinear")
    z = net.encode(Y[8, :5])
    yd = net.decode(z)
    # Without a residual the decoded outputs are an exact chain shape: segment lengths and
    # positions are consistent with the chain's own forward kinematics of its coordinates.
    np.testing.assert_allclose(chains.decode(chains.encode(yd)), yd, rtol=0, atol=1e-12)
    model = check_model(net.to_model())
    zs = model.simulate_states(
        model.lift(Y[8, :1], U[8, :0])[None], model.u_scaler.transform(U[8])[None]
    )[0]
    h = 1e-6
    for z in zs[[0, 7, 20]]:
        J = model.output_jacobian(z)
        fd = np.stack(
            [(model.output(z + h * e) - model.output(z - h * e)) / (2 * h) for e in np.eye(z.size)],
            axis=1,
        )
        np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-7)
    ys = model.y_scaler.inverse_transform(model.simulate(zs[0], model.u_scaler.transform(U[8])))
    np.testing.assert_allclose(ys, net.simulate(Y[8, 0], U[8]), rtol=1e-10, atol=1e-12)
    back = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(back.output(zs[3]), model.output(zs[3]))


def test_residual_starts_at_zero_and_training_learns(tmp_path):
    net, chains, Y, U = untrained(residual=True)
    net.fit(Y[:8], U[:8], epochs=0)
    last = max(int(k.split(".")[1]) for k in net.get_weights() if k.startswith("decoder."))
    W = net.get_weights()[f"decoder.{last}.weight"]
    assert W.shape[0] == 9 + 12 and not W[9:].any() and W[:9].any()
    before = np.sqrt(((net.simulate(Y[8:, 0], U[8:]) - Y[8:]) ** 2).mean())
    net.fit(Y[:8], U[:8], epochs=20, batch_size=64)
    after = np.sqrt(((net.simulate(Y[8:, 0], U[8:]) - Y[8:]) ** 2).mean())
    assert after < 0.7 * before, (before, after)
    net.save(tmp_path / "kin.npz")
    back = DeepKoopman.load(tmp_path / "kin.npz")
    np.testing.assert_array_equal(back.simulate(Y[8:, 0], U[8:]), net.simulate(Y[8:, 0], U[8:]))


def test_bad_input_names_the_argument():
    chains, Y, U = arm_data(2, 8)
    with pytest.raises(TypeError, match="kinematics"):
        DeepKoopman([4], [4], kinematics="chains")
    with pytest.raises(ValueError, match="state_inclusive"):
        DeepKoopman([4], [4], kinematics=chains, state_inclusive=True)
    with pytest.raises(ValueError, match="kinematic_residual"):
        DeepKoopman([4], [4], kinematic_residual=True)
    with pytest.raises(ValueError, match="Y"):
        DeepKoopman([4], [4], kinematics=chains).fit(Y[:, :, :9], U, epochs=1)
