"""How a sensor misreads the world's object states: one noise type for the perception model and
for training's augmentation.

An object's state is (x, y, z, tilt). A camera or a tracker reports it off by Gaussian noise on
x, y and z and on the tilt, and late by whole control steps. A tilt is an angle from the
vertical and cannot be negative: the noisy tilt is |tilt + n| (`misread`), so an upright
object's noise shows folded (its spread is about 0.6 of the std). `runtime.perception` puts a
deployed filter behind such a sensor; `training.augment` shows part of each training batch
through sensors up to one (each perturbed sample's std drawn uniformly up to its settings).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def check_ranges(config: Any, ranges: dict[str, tuple[float, float, str]]) -> None:
    """Refuse a field of `config` outside its (least, most, unit) range, naming it: a field whose
    name ends in `_steps` must be a whole number, every other one a finite number."""
    for name, (least, most, unit) in ranges.items():
        value = getattr(config, name)
        whole = name.endswith("_steps")
        kind = isinstance(value, (int, np.integer)) if whole else _is_number(value)
        if not (kind and not isinstance(value, bool) and math.isfinite(value) and least <= value <= most):
            expected = f"{'an integer' if whole else 'a number'} in [{least:g}, {most:g}] {unit}".rstrip()
            raise ValueError(f"{type(config).__name__}.{name}={value!r}: expected {expected}")


PROBABILITY = (0.0, 1.0, "")
"""The accepted range of a probability or a share."""


def noise_ranges(pos: float, tilt_deg: float, delay_steps: int) -> dict[str, tuple[float, float, str]]:
    """The accepted ranges of a `SensorNoise`'s fields, each from 0 up to its most, in its unit."""
    return {"noise_pos": (0.0, pos, "m"), "noise_tilt_deg": (0.0, tilt_deg, "degrees"), "delay_steps": (0, delay_steps, "steps")}


@dataclass(frozen=True)
class SensorNoise:
    """What a sensor gets wrong of each object's state. Every default is exact and on time."""

    noise_pos: float = 0.0
    """Std of the Gaussian noise on each of an object's x, y and z, m."""
    noise_tilt_deg: float = 0.0
    """Std of the Gaussian noise on an object's tilt, degrees (the noisy tilt is folded at 0)."""
    delay_steps: int = 0
    """Whole control steps by which the objects' states arrive late."""

    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = noise_ranges(0.5, 90.0, 10_000)
    """Each setting's accepted range. A sensor off by half a metre, or by 90 degrees, no longer
    sees a table; a delay of 10,000 steps (400 s at 40 ms) is longer than any episode."""

    def __post_init__(self) -> None:
        check_ranges(self, self.RANGES)

    @property
    def noisy(self) -> bool:
        """Whether the sensor adds noise (a delay alone is not noise)."""
        return self.noise_pos > 0 or self.noise_tilt_deg > 0

    def to_dict(self) -> dict[str, Any]:
        """Every field, by name (what a benchmark row, a card or a training record keeps)."""
        return asdict(self)


def misread(states: np.ndarray, position: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """states (..., 4) x, y, z, tilt seen with `position` (..., 3) added to x, y, z and `tilt` (...)
    to the tilt, folded at 0 (|tilt + n|). Changes `states` in place and returns it."""
    states[..., :3] += position
    states[..., 3] = np.abs(states[..., 3] + tilt)
    return states
