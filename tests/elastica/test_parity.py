"""The same PyElastica-style scripts under `elastica` (pyelastica 1.0.0) and
`softkoop.elastica` (parametrised import): recorded callback data must agree to 1e-9."""

import importlib
import warnings

import numpy as np
import pytest

from helpers import elastica_scripts as scripts

elastica = pytest.importorskip("elastica")

_CACHE: dict = {}


def run(name: str, backend: str):
    key = (name, backend)
    if key not in _CACHE:
        ea = importlib.import_module(backend)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _CACHE[key] = scripts.SCRIPTS[name](ea)
    return _CACHE[key]


@pytest.fixture(scope="module", params=["elastica", "softkoop.elastica"])
def backend(request):
    return request.param


@pytest.mark.parametrize("name", sorted(scripts.SCRIPTS))
def test_script_runs_under_both_imports(name, backend):
    data = run(name, backend)
    pos = [v for k, v in data.items() if k.endswith("position")]
    assert pos and all(p.shape[0] >= 2 and np.all(np.isfinite(p)) for p in pos)


@pytest.mark.parametrize("name", sorted(scripts.SCRIPTS))
def test_callback_data_agree(name):
    ref = run(name, "elastica")
    ours = run(name, "softkoop.elastica")
    assert ref.keys() == ours.keys()
    for k in ref:
        assert ref[k].shape == ours[k].shape, k
        if k.endswith("step"):
            np.testing.assert_array_equal(ours[k], ref[k])
        elif k.endswith("time"):
            np.testing.assert_allclose(ours[k], ref[k], rtol=0, atol=1e-12)
        else:
            # positions [m] and lengths [m] to 1e-9 m; directors, velocities, omegas likewise
            err = float(np.max(np.abs(ours[k] - ref[k])))
            assert err <= 1e-9, f"{name}: {k} differs by {err:.3e}"
    # the scripts really move: the comparison is not between two resting rods
    moved = max(
        float(np.max(np.abs(v[-1] - v[0]))) for k, v in ref.items() if k.endswith("position")
    )
    assert moved > 1e-4
