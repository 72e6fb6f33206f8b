"""Helpers shared by the package's dataclass configs."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import field, fields
from typing import Any


def from_known_fields(cls, values: dict[str, Any], error: type[Exception] = ValueError):
    """`cls(**values)`, refusing with `error` any key that is not a field of the dataclass `cls`."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise error(f"unknown {cls.__name__} field(s) {unknown}; known fields: {sorted(known)}")
    return cls(**values)


def checked(default: Any, expected: str, ok: Callable[[Any], bool]) -> Any:
    """A dataclass field of `default` that `check_fields` refuses unless `ok(value)`, saying it
    expected `expected`: the rule is written once, beside the field it guards."""
    return field(default=default, metadata={"check": (expected, ok)})


def positive(default: float) -> Any:
    """A field that must hold a finite number > 0."""
    return checked(default, "a positive number", lambda v: _real(v) and math.isfinite(v) and v > 0)


def at_least(low: int, default: int) -> Any:
    """A field that must hold an integer >= `low`."""
    return checked(default, f"an integer >= {low}", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= low)


def check_fields(config: Any) -> None:
    """Refuse the first field of the dataclass instance `config` whose `checked` rule fails, naming
    the class, the field, its value and what was expected (call from `__post_init__`)."""
    for f in fields(config):
        rule = f.metadata.get("check")
        if rule is not None and not rule[1](value := getattr(config, f.name)):
            raise ValueError(f"{type(config).__name__}.{f.name}={value!r}: expected {rule[0]}")


def _real(value: Any) -> bool:
    """Whether `value` is an int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)
