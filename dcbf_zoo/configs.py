"""Helpers shared by the package's dataclass configs."""

from __future__ import annotations

from dataclasses import fields
from typing import Any


def from_known_fields(cls, values: dict[str, Any], error: type[Exception] = ValueError):
    """`cls(**values)`, refusing with `error` any key that is not a field of the dataclass `cls`."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise error(f"unknown {cls.__name__} field(s) {unknown}; known fields: {sorted(known)}")
    return cls(**values)
