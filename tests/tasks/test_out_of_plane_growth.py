"""softkoop.tasks.out_of_plane_growth: the growth rate of a planar equilibrium's out-of-plane mode."""

import numpy as np
import pytest

from softkoop import shapes
from softkoop.tasks.out_of_plane_growth import out_of_plane_growth


@pytest.fixture(scope="module")
def arm():
    import softkoop.rod as rod

    return rod.soft_arm(torque_scale=80.0)


def test_a_small_bend_decays_and_the_suite_tip_loop_grows(arm):
    st = shapes.ArmPlanarStatics(arm.config)
    small = np.full(st.n_control_points, 0.1)  # held stably on the plant (a uniform small bend)
    g = out_of_plane_growth(arm, small, max_s=1.5)
    assert g.growth_per_s < 0
    # the equilibrium is the planar statics' one, in the x–z plane
    assert np.abs(g.positions[:, 1]).max() < 1e-9
    np.testing.assert_allclose(g.positions[-1, [0, 2]], st.nodes(small)[-1], atol=5e-3)
    # a strong loop through the set point region grows out of its plane (it whirls)
    loop = np.full(st.n_control_points, 0.9)
    assert out_of_plane_growth(arm, loop).growth_per_s > 1.0


def test_bad_arguments_name_themselves(arm):
    with pytest.raises(ValueError, match="planar_values"):
        out_of_plane_growth(arm, np.zeros(3))
    with pytest.raises(ValueError, match="planar_values"):
        out_of_plane_growth(arm, np.full(5, np.nan))
    with pytest.raises(ValueError, match="push"):
        out_of_plane_growth(arm, np.zeros(5), push=0.0)
    with pytest.raises(ValueError, match="settle_s"):
        out_of_plane_growth(arm, np.zeros(5), settle_s=-1.0)
