"""Files written by the single-module ``softkoop.deep`` (before it became a package) still load:
a saved model (.npz) and a pickled EncoderLift (a LinearModel's lift), and both reproduce the
rollout and the lift values recorded when they were written. New pickles name the public
``softkoop.deep`` path, not the private module a class lives in."""

import pathlib
import pickle
import pickletools

import numpy as np

from softkoop.deep import DeepKoopman, EncoderLift

DATA = pathlib.Path(__file__).with_name("data")


def test_a_model_saved_by_the_single_module_loads_and_predicts_the_same():
    ref = np.load(DATA / "deep_v1_expected.npz")
    m = DeepKoopman.load(DATA / "deep_v1.npz")
    assert m.epochs_done == 2 and m.config["encoder"] == [5, 3] and m.n_delays == 1
    np.testing.assert_allclose(
        m.simulate(ref["Y"][:, :2], ref["U"][:, 1:]), ref["rollout"], rtol=1e-12, atol=1e-12
    )
    m.fit(ref["Y"], ref["U"], epochs=3, batch_size=8, keep_weights=True)  # and trains on
    assert m.epochs_done == 3


def test_an_encoder_lift_pickled_by_the_single_module_unpickles_and_evaluates_the_same():
    ref = np.load(DATA / "deep_v1_expected.npz")
    with open(DATA / "encoder_lift_v1.pkl", "rb") as f:
        lift = pickle.load(f)
    assert type(lift) is EncoderLift
    m = DeepKoopman.load(DATA / "deep_v1.npz")
    z = lift(m.y_scaler.transform(ref["Y"][0, :2]), m.u_scaler.transform(ref["U"][0, :1]))
    np.testing.assert_allclose(z, ref["lift"], rtol=1e-12, atol=1e-12)


def test_new_pickles_name_the_public_module():
    m = DeepKoopman.load(DATA / "deep_v1.npz")
    blob = pickle.dumps(m.to_linear_model("state"))
    names = [
        arg
        for op, arg, _ in pickletools.genops(blob)
        if op.name in ("SHORT_BINUNICODE", "BINUNICODE")
    ]
    assert "softkoop.deep" in names and "EncoderLift" in names
    assert not any(str(n).startswith("softkoop.deep._") for n in names)
    assert DeepKoopman.__module__ == EncoderLift.__module__ == "softkoop.deep"
