"""One episode's watch over the barrier's operating envelope: each step's ways outside it, each
kind warned once per episode (or raised, when strict). The kinds: period, speed, geometry, push
height, the noise measured on the objects' states, and the masses (where the caller can read them)."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from dcbf_zoo.runtime.envelope import (
    Envelope,
    EnvelopeError,
    EnvelopeWarning,
    geometry_problem,
    is_close,
    mass_problem,
    noise_problem,
    period_problem,
    push_height_problem,
    speed_problem,
)
from dcbf_zoo.runtime.estimate import NoiseLevel


class InputWarning(UserWarning):
    """A step's input was read but could not be acted on (a clock that did not advance, no object
    seen): the filter gave no move."""


class EnvelopeWatch:
    """Checks steps against `envelope`, remembering what it found inside so as not to check it again."""

    def __init__(self, envelope: Envelope, max_step: float, strict: bool) -> None:
        self.envelope, self.max_step, self.strict = envelope, max_step, strict
        self.reset()

    def reset(self) -> None:
        """Forget every warning and every verdict (at the start of an episode)."""
        self._warned: set[str] = set()
        self._checked_period, self._checked_step = -1.0, -1.0  # a period and step length found inside
        self._sizes_seen: np.ndarray | None = None
        self._sizes_verdict: str | None = None

    def notice(self, kind: str, text: str) -> None:
        """Warn of `text` once per episode for each `kind` of input the filter could read but not act
        on (`InputWarning`); strict or not, the step's zero move is the answer, not an error."""
        if kind not in self._warned:
            self._warned.add(kind)
            warnings.warn(f"dcbf_zoo filter: {text}", InputWarning, stacklevel=4)

    def check_masses(self, masses) -> str | None:
        """The masses' (N,) kg way outside the envelope, warned once per episode (raised when
        strict); None inside or where the envelope states no masses. Called once per episode by a
        filter that reads masses (`MujocoSafetyFilter`): the warning names the line that called it."""
        problem = mass_problem(self.envelope, masses)
        if problem and self.strict:
            raise EnvelopeError(f"outside the barrier's envelope: {problem}")
        if problem and "mass" not in self._warned:
            self._warned.add("mass")
            warnings.warn(f"dcbf_zoo filter outside the barrier's envelope: {problem}", EnvelopeWarning, stacklevel=3)
        return problem

    def _geometry(self, sizes: np.ndarray) -> str | None:
        """The sizes' verdict, kept while the same sizes come back (they rarely change in an episode)."""
        if self._sizes_seen is None or self._sizes_seen.shape != sizes.shape or not np.array_equal(self._sizes_seen, sizes):
            self._sizes_seen, self._sizes_verdict = sizes.copy(), geometry_problem(self.envelope, sizes)
        return self._sizes_verdict

    def check(self, period: float, u: np.ndarray, sizes: Any, push_height: float | None, noise: NoiseLevel | None = None) -> list[str]:
        """This step's ways outside the envelope; each kind warned once per episode (or raised when strict).
        `noise`: the level measured so far on the objects' states (`estimate.NoiseMeter`).

        The speed is the commanded step as the filter takes it (clipped to its largest step, as
        at any period) per period: at the barrier's period a longer command is only clipped.
        Called from the filter's `step`: the warning names the line that called the step."""
        step = min(math.hypot(float(u[0]), float(u[1])), self.max_step)
        found: dict[str, str | None] = {}
        if not (is_close(period, self._checked_period) and step <= self._checked_step):
            found["period"] = period_problem(self.envelope, period)
            found["speed"] = speed_problem(self.envelope, step, period)
            if not (found["period"] or found["speed"]):  # remember a period and step found inside
                same = is_close(period, self._checked_period)
                self._checked_period, self._checked_step = period, max(step, self._checked_step) if same else step
        if sizes is not None:
            found["geometry"] = self._geometry(np.asarray(sizes, dtype=np.float64))
        found["push_height"] = push_height_problem(self.envelope, push_height)
        if noise is not None and noise.seen:
            found["noise"] = noise_problem(self.envelope, noise.position, math.degrees(noise.tilt))
        problems = {kind: text for kind, text in found.items() if text}
        for kind, text in problems.items():
            if self.strict:
                raise EnvelopeError(f"outside the barrier's envelope: {text}")
            if kind not in self._warned:
                self._warned.add(kind)
                warnings.warn(f"dcbf_zoo filter outside the barrier's envelope: {text}", EnvelopeWarning, stacklevel=3)
        return list(problems.values())
