"""Run one PyElastica-shaped script under pyelastica 1.0.0 and softkoop.elastica and compare
what its callback recorded (positions to 1e-9 m, energies to 1e-12 relative)."""

import importlib
import warnings

import numpy as np

ENGINES = ("elastica", "softkoop.elastica")


def engine(name):
    return importlib.import_module(name)


def recorder(ea, every):
    """A CallBackBaseClass subclass of ``ea`` recording time, positions, velocities and the
    bending and shear energies every ``every`` steps into the dict it is given."""

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip, store):
            super().__init__()
            self.every, self.store = step_skip, store

        def make_callback(self, system, time, current_step):
            if current_step % self.every:
                return
            s = self.store
            s.setdefault("time", []).append(float(time))
            s.setdefault("position", []).append(system.position_collection.copy())
            s.setdefault("velocity", []).append(system.velocity_collection.copy())
            s.setdefault("bending", []).append(float(system.compute_bending_energy()))
            s.setdefault("shear", []).append(float(system.compute_shear_energy()))

    return Record


def straight_rod(
    ea, n=20, length=1.0, radius=0.025, E=1e6, direction=(1.0, 0.0, 0.0), start=(0.0, 0.0, 0.0)
):
    """``ea.CosseratRod.straight_rod`` of density 1000 kg/m³, G = E/3, normal (0, 1, 0)."""
    return ea.CosseratRod.straight_rod(
        n,
        np.array(start),
        np.array(direction),
        np.array([0.0, 1.0, 0.0]),
        length,
        radius,
        1000.0,
        youngs_modulus=E,
        shear_modulus=E / 3.0,
    )


def run_both(script, *args, **kwargs):
    """``script(ea, *args, **kwargs) -> dict of lists`` under both engines; (ref, ours) as dicts
    of arrays."""
    out = []
    for name in ENGINES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = script(engine(name), *args, **kwargs)
        out.append({k: np.asarray(v) for k, v in rec.items()})
    return out


def assert_same_motion(ref, got, moved=1e-4, energy_rtol=1e-12):
    """Same samples, positions within 1e-9 m, energies within ``energy_rtol`` of the run's
    largest elastic (bending + shear) energy, and the script did move the rod by more than ``moved`` [m] (so
    the comparison means something).

    The energies are compared on the scale of the total elastic energy, not each on its own:
    one of them alone can be ill-conditioned (a strain ε carries a relative rounding error of
    about 1e-16/ε, so a nearly unstretched rod's shear energy differs by ~1e-11 relative between
    two implementations whose positions agree to a few ulp).
    """
    np.testing.assert_array_equal(got["time"], ref["time"])
    assert np.max(np.abs(ref["position"][-1] - ref["position"][0])) > moved
    np.testing.assert_allclose(got["position"], ref["position"], rtol=0, atol=1e-9)
    scale = np.max(np.abs(ref["bending"]) + np.abs(ref["shear"]))
    assert scale > 0.0
    for e in ("bending", "shear"):
        np.testing.assert_allclose(got[e], ref[e], rtol=0, atol=energy_rtol * scale, err_msg=e)
