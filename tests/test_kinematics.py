"""KinematicChains: encode/decode round trip, analytic jacobian vs finite differences, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from softkoop.kinematics import KinematicChains, _base_frame


def _arm_chains():
    return KinematicChains(
        6, [[0, 1, 2, 3, 4, 5]], [_base_frame([0, 0, 1], [1, 0, 0])], [np.zeros(3)]
    )


def _random_q(chains, S, rng, scale=0.8):
    q = np.zeros((S, chains.n_coordinates))
    for base_at, _off in chains._layout:
        if base_at is not None:
            q[:, base_at : base_at + 3] = rng.normal(size=(S, 3))
    for c, (_base_at, off) in zip(chains.chains, chains._layout):
        for i in range(len(c) - 1):
            w = rng.normal(scale=scale, size=(S, 2))
            norm = np.linalg.norm(w, axis=1, keepdims=True)
            # the encoding returns rotation angles in [0, pi): keep the drawn ones there
            q[:, off + 3 * i : off + 3 * i + 2] = w * np.minimum(
                1.0, 2.5 / np.maximum(norm, 1e-300)
            )
            q[:, off + 3 * i + 2] = rng.uniform(0.1, 0.3, S)
    q[:, chains._loose_at :] = rng.normal(size=(S, chains.n_coordinates - chains._loose_at))
    return q


def test_round_trip_is_exact_for_the_arm():
    kc = _arm_chains()
    rng = np.random.default_rng(0)
    q = _random_q(kc, 200, rng)
    q[0] = 0.0
    q[0, 2::3] = 0.2  # the straight arm at rest: every rotation is zero
    q[1, :2] = 1e-9  # tiny rotations use the series branch
    Y = kc.decode(q)
    assert Y.shape == (200, 18)
    np.testing.assert_allclose(
        Y[0].reshape(6, 3), np.outer(np.arange(6) * 0.2, [0, 0, 1]), atol=1e-15
    )
    q2 = kc.encode(Y)
    assert np.abs(q2 - q).max() < 1e-13
    assert np.abs(kc.decode(q2) - Y).max() < 2e-15
    # one sample as a 1-D vector
    np.testing.assert_array_equal(kc.encode(Y[5]), q2[5])


def test_encoding_matches_the_definition():
    """ω_1 is the minimal rotation taking d3 onto the first tangent (hand-computed case)."""
    kc = _arm_chains()
    P = np.zeros((6, 3))
    P[1] = [0.0, 0.0, 0.2]
    t = np.array([np.sin(0.3), 0.0, np.cos(0.3)])  # second segment tilted by 0.3 rad towards +x
    for j in range(2, 6):
        P[j] = P[j - 1] + 0.2 * t
    q = kc.encode(P.ravel())
    # rotation axis e3 × t ∝ +y, angle 0.3; all later segments are straight relative to it
    np.testing.assert_allclose(q[3:6], [0.0, 0.3, 0.2], atol=1e-15)
    np.testing.assert_allclose(q[6:], np.tile([0.0, 0.0, 0.2], 3), atol=1e-15)


def test_free_bases_and_loose_points_round_trip():
    kc = KinematicChains(
        7,
        [[1, 2, 3], [4, 6]],
        [_base_frame([1, 0, 0]), _base_frame([0, 0, 1])],
        [None, np.array([0.5, 0.0, 0.0])],
    )
    assert kc.loose == [0, 5]
    rng = np.random.default_rng(1)
    q = _random_q(kc, 30, rng)
    Y = kc.decode(q)
    assert np.abs(kc.encode(Y) - q).max() < 1e-13
    # q: free base xyz, 2 x (ω_x, ω_y, l); 1 x (ω_x, ω_y, l) after the fixed base; loose xyz
    assert kc.n_coordinates == 18
    np.testing.assert_array_equal(np.flatnonzero(kc.bending_mask()), [3, 4, 6, 7, 9, 10])


@pytest.mark.parametrize(
    "make",
    [
        _arm_chains,
        lambda: KinematicChains(
            7,
            [[1, 2, 3], [4, 6]],
            [_base_frame([1, 0, 0]), _base_frame([0, 0, 1])],
            [None, np.array([0.5, 0.0, 0.0])],
        ),
    ],
)
def test_jacobian_matches_finite_differences(make):
    kc = make()
    rng = np.random.default_rng(2)
    q = _random_q(kc, 5, rng)
    q[0, :2] = 0.0  # straight first segment: the series branch of J_l
    _, J = kc.decode(q, jacobian=True)
    h = 1e-6
    fd = np.stack(
        [(kc.decode(q + h * e) - kc.decode(q - h * e)) / (2 * h) for e in np.eye(kc.n_coordinates)],
        axis=-1,
    )
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_bad_input_names_the_argument():
    kc = _arm_chains()
    with pytest.raises(ValueError, match="Y: expected shape"):
        kc.encode(np.zeros((3, 17)))
    with pytest.raises(ValueError, match="coincide"):
        kc.encode(np.zeros(18))
    with pytest.raises(ValueError, match="Q.*NaN"):
        kc.decode(np.full(15, np.nan))
    folded = np.zeros((6, 3))
    folded[1] = [0, 0, 0.2]
    folded[2] = [0, 0, 0.0 + 1e-12]  # straight back down
    folded[3:] = folded[2] + np.outer(np.arange(1, 4), [0.1, 0, 0])
    with pytest.raises(ValueError, match="folds back"):
        kc.encode(folded.ravel())
    with pytest.raises(ValueError, match="chains\\[0\\]"):
        KinematicChains(3, [[0]], [np.eye(3)])
    with pytest.raises(ValueError, match="base_frames\\[0\\]"):
        KinematicChains(3, [[0, 1, 2]], [2 * np.eye(3)])


def test_chains_of_the_soft_arm_model():
    import softkoop.rod as rod

    arm = rod.soft_arm(n_elements=10)
    kc = KinematicChains.from_rod_model(arm)
    assert kc.chains == [[0, 1, 2, 3, 4, 5]]
    np.testing.assert_allclose(kc.fixed_bases[0], [0, 0, 0])
    np.testing.assert_allclose(kc.base_frames[0][:, 2], [0, 0, 1])
    rest = np.concatenate(
        [
            p[:, n] if p.shape[0] == 3 else p[n]
            for p in arm.rest_positions()
            for n in arm.tracking_indices[:, 1]
        ]
    )
    q = kc.encode(rest)
    np.testing.assert_allclose(q.reshape(5, 3), np.tile([0, 0, 0.2], (5, 1)), atol=1e-15)
    spec_kc = KinematicChains.from_spec(kc.spec())
    np.testing.assert_array_equal(spec_kc.decode(q), kc.decode(q))


def test_grid_chains_start_at_each_rods_clamped_or_joined_end():
    import softkoop.rod as rod

    g = rod.grid(2)
    y = g.simulate(np.random.default_rng(0).uniform(-1, 1, (20, g.n_inputs))).y
    kc = KinematicChains.from_rod_model(g, [y])
    assert len(kc.chains) == 12
    # clamped at the bottom edge: 2 horizontal rods and 3 vertical ones; the rest are joined
    assert sum(b is not None for b in kc.fixed_bases) == 5
    assert kc.n_coordinates == 12 * 5 * 3 + 7 * 3
    q = kc.encode(y)
    assert np.abs(kc.decode(q) - y).max() < 1e-15
    _, J = kc.decode(q[7], jacobian=True)
    h = 1e-6
    fd = np.column_stack(
        [
            (kc.decode(q[7] + h * e) - kc.decode(q[7] - h * e)) / (2 * h)
            for e in np.eye(kc.n_coordinates)
        ]
    )
    np.testing.assert_allclose(J, fd, atol=1e-8)


@pytest.mark.parametrize("which", ["arm", "free_and_loose", "grid"])
def test_core_encoding_matches_the_numpy_definition(which):
    """The C++ encoding equals the numpy one written from the definition, to round-off."""
    from helpers.kinematics_reference import encode_reference

    rng = np.random.default_rng(3)
    if which == "grid":
        import softkoop.rod as rod

        g = rod.grid(2)
        Y = g.simulate(rng.uniform(-1, 1, (20, g.n_inputs))).y
        kc = KinematicChains.from_rod_model(g, [Y])
    else:
        kc = (
            _arm_chains()
            if which == "arm"
            else KinematicChains(
                7,
                [[1, 2, 3], [4, 6]],
                [_base_frame([1, 0, 0]), _base_frame([0, 0, 1])],
                [None, np.array([0.5, 0.0, 0.0])],
            )
        )
        q = _random_q(kc, 100, rng)
        q[0, :2] = 1e-9  # the series branch
        Y = kc.decode(q)
    ref = encode_reference(kc, Y)
    got = kc.encode(Y)
    scale = np.maximum(1.0, np.abs(ref))
    assert np.abs(got - ref).max() / scale.max() < 1e-13
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)
    # strided (non-contiguous) input gives the same coordinates
    np.testing.assert_array_equal(kc.encode(np.asfortranarray(Y)), got)


def test_pickle_rebuilds_the_core_encoder():
    import pickle

    kc = _arm_chains()
    y = kc.decode(_random_q(kc, 4, np.random.default_rng(5)))
    other = pickle.loads(pickle.dumps(kc))
    np.testing.assert_array_equal(other.encode(y), kc.encode(y))
    assert other.spec() == kc.spec()


def test_core_decoding_matches_the_numpy_forward_kinematics():
    """The C++ read-out (decode without jacobian) against the numpy one (the jacobian path),
    on the arm (fixed base) and a grid (free bases, joined ends, loose points)."""
    import softkoop.rod as rod

    rng = np.random.default_rng(3)
    g = rod.grid(2)
    y = g.simulate(rng.uniform(-1, 1, (20, g.n_inputs))).y
    for kc in (_arm_chains(), KinematicChains.from_rod_model(g, [y])):
        q = _random_q(kc, 50, rng)
        Y = kc.decode(q)
        Y_np = np.stack([kc.decode(qi, jacobian=True)[0] for qi in q])
        assert np.abs(Y - Y_np).max() < 1e-14
        np.testing.assert_array_equal(kc.decode(q[4]), Y[4])
    with pytest.raises(ValueError, match="Q: expected shape"):
        kc.decode(np.zeros((2, kc.n_coordinates + 1)))
