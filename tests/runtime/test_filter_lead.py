"""The filter's lead: a robot that meets objects more stiffly than the barrier's sphere has its move judged longer."""

import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo.runtime import FilterConfig, SafetyFilter

UPRIGHT = lambda x, y: [x, y, 0.1, 0.0]


def test_a_lead_judges_the_move_longer_and_still_returns_the_move_itself():
    # a full step forward ends 10.5 cm from the object (B = +0.005); judged twice as long (lead 1)
    # it would end 9.5 cm away, unsafe, so a shorter or turned move is chosen
    objects, u_nom = [UPRIGHT(0.115, 0)], np.array([0.01, 0])
    u, info = SafetyFilter(DiscBarrier(clearance=0.1)).step([0, 0], objects, u_nom)
    assert info["nominal_kept"] and info["b_global"] == pytest.approx(0.005)
    u, info = SafetyFilter(DiscBarrier(clearance=0.1), lead=1.0).step([0, 0], objects, u_nom)
    assert not info["nominal_kept"] and not info["fallback"]
    assert np.linalg.norm(u) <= 0.01 + 1e-12
    assert np.linalg.norm(np.array([0.115, 0]) - 2 * u) >= 0.1 - 1e-9  # safe as judged: r + (1 + lead) u
    assert info["b_global"] >= 0


def test_a_lead_out_of_range_is_refused_by_name():
    for bad in (-0.1, float("nan"), 6.0):
        with pytest.raises(ValueError, match=r"FilterConfig.lead="):
            FilterConfig(lead=bad)
