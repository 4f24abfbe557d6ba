"""softkoop.output_weights: scaled-output weights whose cost is the error in metres."""

import numpy as np
import pytest

try:
    from softkoop.edmd import EDMD

    HAVE_CORE = True
except ImportError:  # no compiled core in this build
    HAVE_CORE = False

from softkoop.output_weights import metric_output_weights

needs_core = pytest.mark.skipif(not HAVE_CORE, reason="needs the compiled core")


@needs_core
def test_metric_weights_give_the_error_in_metres():
    rng = np.random.default_rng(0)
    scale = np.array([0.001, 0.05, 0.0, 0.02])  # one channel never moves (a clamped point)
    Y = [rng.uniform(-1, 1, (50, 4)) * scale + [0.1, 0.0, 0.3, 0.0] for _ in range(3)]
    U = [rng.uniform(-1, 1, (50, 1)) for _ in range(3)]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lm = EDMD(delays=0).fit(Y, U).model_
    w = metric_output_weights(lm)
    assert w[2] == 0.0 and w.max() == 1.0
    y, r = Y[0][5], Y[1][7]
    ys, rs = lm.y_scaler.transform(y), lm.y_scaler.transform(r)
    hmax = lm.y_scaler.half_range[~lm.y_scaler.constant].max()
    assert np.isclose(np.sum(w * (ys - rs) ** 2) * hmax**2, np.sum((y - r)[[0, 1, 3]] ** 2))
    assert metric_output_weights(lm, moving=[1, 0, 1, 1])[1] == 0.0
    with pytest.raises(ValueError, match="moving"):
        metric_output_weights(lm, moving=[0, 0, 0, 0])
