"""The quasi-static criterion: a bottle pushed at height h tips iff mu > r / h, else it slides."""

import pytest

from dcbf_zoo.sim.probes import push_single_bottle

# (friction, push height): r / h is 0.28 to 1.25, every case at least 0.1 from the boundary mu = r / h.
CASES = [
    (0.60, 0.15),  # r/h 0.33: tip
    (0.50, 0.18),  # r/h 0.28: tip
    (0.90, 0.10),  # r/h 0.50: tip
    (0.55, 0.12),  # r/h 0.42: tip (the package's end-effector height)
    (0.20, 0.15),  # r/h 0.33: slide
    (0.30, 0.12),  # r/h 0.42: slide
    (0.45, 0.08),  # r/h 0.62: slide
    (0.70, 0.06),  # r/h 0.83: slide
    (0.30, 0.05),  # r/h 1.00: slide
]


@pytest.mark.parametrize("friction, height", CASES)
def test_tips_or_slides_as_the_quasi_static_criterion_predicts(friction, height):
    outcome = push_single_bottle(friction, height)
    assert abs(friction - outcome.critical_friction) >= 0.1
    assert outcome.observed == outcome.predicted, outcome
    if outcome.predicted == "slide":
        assert outcome.slide > 0.05 and outcome.max_tilt_deg < 5


def test_mass_does_not_change_the_outcome():
    assert push_single_bottle(0.55, 0.12, mass=1.3).observed == push_single_bottle(0.55, 0.12, mass=2.0).observed == "tip"
