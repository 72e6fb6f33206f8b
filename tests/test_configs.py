"""Field rules written beside their fields (`dcbf_zoo.configs.checked`): each config refuses a bad
value naming the class, the field, the value and what was expected."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from dcbf_zoo.configs import at_least, check_fields, checked, positive
from dcbf_zoo.control import APFConfig
from dcbf_zoo.evaluation.rounds import EvalConfig
from dcbf_zoo.runtime.settings import FilterConfig


@dataclass(frozen=True)
class _Toy:
    gain: float = positive(1.0)
    count: int = at_least(2, 3)
    name: str = checked("a", "a one-letter name", lambda v: isinstance(v, str) and len(v) == 1)

    def __post_init__(self) -> None:
        check_fields(self)


def test_the_defaults_pass_and_each_rule_names_what_it_expected():
    assert _Toy() == _Toy(1.0, 3, "a")
    for bad, said in (
        ({"gain": 0.0}, "_Toy.gain=0.0: expected a positive number"),
        ({"gain": float("inf")}, "_Toy.gain=inf: expected a positive number"),
        ({"gain": True}, "_Toy.gain=True: expected a positive number"),
        ({"count": 1}, "_Toy.count=1: expected an integer >= 2"),
        ({"count": 2.5}, "_Toy.count=2.5: expected an integer >= 2"),
        ({"name": "ab"}, "_Toy.name='ab': expected a one-letter name"),
    ):
        with pytest.raises(ValueError) as caught:
            _Toy(**bad)
        assert str(caught.value) == said


@pytest.mark.parametrize(
    "make, said",
    [
        (lambda: APFConfig(clearance=-0.01), "APFConfig.clearance=-0.01: expected a positive number"),
        (lambda: APFConfig(oscillation_length=0), "APFConfig.oscillation_length=0: expected an integer >= 1"),
        (lambda: APFConfig(directions=2), "APFConfig.directions=2: expected an integer >= 3"),
        (lambda: EvalConfig(episodes=0), "EvalConfig.episodes=0: expected an integer >= 1"),
        (lambda: EvalConfig(grid=1), "EvalConfig.grid=1: expected an integer >= 2"),
        (lambda: EvalConfig(push_steps=-1), "EvalConfig.push_steps=-1: expected an integer >= 0"),
        (lambda: FilterConfig(radius=0.0), "FilterConfig.radius=0.0: expected a positive number"),
        (lambda: FilterConfig(lengths=0), "FilterConfig.lengths=0: expected an integer >= 1"),
    ],
)
def test_the_configs_refuse_a_bad_field_by_name(make, said):
    with pytest.raises(ValueError) as caught:
        make()
    assert str(caught.value) == said


def test_the_rules_leave_defaults_and_fields_as_they_were():
    assert APFConfig() == APFConfig(5.0, 50.0, 1.2, 3, 0.02, 8)
    assert EvalConfig() == EvalConfig(objects=40, episodes=10, seed=1000, grid=41, push_steps=30, family="bottles")
    assert FilterConfig().radius == 0.3 and FilterConfig().lengths == 4 and FilterConfig().max_step == 0.01
