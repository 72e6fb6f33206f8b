"""A seeded perception model: the objects as a camera or a tracker would report them (issue 24).

Every state the zoo's barriers were trained on is the simulator's own. A deployed robot sees
its objects late, off by millimetres and a degree or two, and some of them not at all for a
while. `Perception` turns the package's one `Observation` (`dcbf_zoo.sim.world`) into what
such a sensor reports, so that a filter can be tried against it before a robot is:

- noise: `dcbf_zoo.sim.sensing` (the one noise type training's augmentation shares), fresh
  every call: `noise_pos` std on each of x, y and z, `noise_tilt_deg` std on the tilt, folded at 0;
- delay: the objects of `delay_steps` calls ago (the first call's at an episode's start, as
  though the scene had stood still before it);
- occlusion: each step, each object in view starts to be hidden with probability `dropout`;
  a hidden object is missing for exactly `dropout_steps` calls, then seen for at least one;
- appearance: a fraction `appear` of the objects is unseen until a call drawn per object in
  1..`appear_steps`, then seen (an object that comes into view mid-episode).

A missing object is a NaN row: N stays, so an object keeps its row, as a tracker keeps an
identity. The robot, the goal and the geometry are passed on untouched: they are the robot's
own knowledge, not the camera's. Noise, occlusion and appearance draw from three generators
spawned from one seed, so changing one setting does not change what the others draw.
"""

from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from dcbf_zoo.configs import from_known_fields
from dcbf_zoo.sim.sensing import PROBABILITY, SensorNoise, misread

SPEC_KEYS = {
    "noise": "noise_pos",
    "tilt": "noise_tilt_deg",
    "delay": "delay_steps",
    "dropout": "dropout",
    "dropout_steps": "dropout_steps",
    "appear": "appear",
    "appear_steps": "appear_steps",
}
"""The short keys of a CLI spec ("noise=0.005,tilt=1.5,delay=1") and the fields they set (a
field's own name is accepted too)."""


INTEGER = re.compile(r"[-+]?[0-9]+")
DECIMAL = re.compile(r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")
"""What a spec's values may be written as: a sign, ASCII digits, a point and an exponent, nothing else
(the ranges then refuse a negative one by name)."""


@dataclass(frozen=True)
class PerceptionConfig(SensorNoise):
    """What the sensor gets wrong: its noise and delay (`SensorNoise`), occlusions and objects
    that come into view late. Every default is an exact, complete, on-time observation."""

    dropout: float = 0.0
    """Probability, per object in view per step, that an occlusion starts."""
    dropout_steps: int = 5
    """Steps an occluded object stays missing."""
    appear: float = 0.0
    """Fraction of the objects (rounded) unseen at an episode's start, each appearing at a step drawn in 1..appear_steps."""
    appear_steps: int = 50
    """Latest step at which an object that appears mid-episode comes into view."""

    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {
        **SensorNoise.RANGES,
        **dict.fromkeys(("dropout", "appear"), PROBABILITY),
        **dict.fromkeys(("dropout_steps", "appear_steps"), (1, 1_000_000, "steps")),
    }
    """Each setting's accepted range (the noise's, `SensorNoise.RANGES`; probabilities are probabilities)."""

    @classmethod
    def parse(cls, spec: str) -> PerceptionConfig:
        """From a CLI spec of comma-separated key=value pairs, e.g.
        "noise=0.005,tilt=1.5,delay=1,dropout=0.02,dropout_steps=5" (keys: `SPEC_KEYS`, or the
        field names). An empty spec is exact perception. A bad key or value is refused in one line
        that names it and the accepted keys."""
        accepted = ", ".join(SPEC_KEYS)
        integers = {f.name for f in fields(cls) if f.type in ("int", int)}
        values: dict[str, Any] = {}
        for item in (part.strip() for part in spec.split(",")):
            if not item:
                continue
            key, sep, text = (s.strip() for s in item.partition("="))
            name = SPEC_KEYS.get(key, key if key in SPEC_KEYS.values() else None)
            if not sep or name is None:
                raise ValueError(f"perception spec {spec!r}: {item!r} is not key=value with a known key; accepted keys: {accepted}")
            if name in values:
                raise ValueError(f"perception spec {spec!r}: {key} given twice; accepted keys: {accepted}")
            pattern = INTEGER if name in integers else DECIMAL
            if not pattern.fullmatch(text):  # int() and float() also take '1_000', Arabic digits and 'inf'
                kind = "an integer (ASCII digits only)" if name in integers else "a number (plain ASCII decimal, e.g. 0.005 or 5e-3)"
                raise ValueError(f"perception spec {spec!r}: {key}={text!r} is not {kind}; accepted keys: {accepted}")
            values[name] = int(text) if name in integers else float(text)
        try:
            return from_known_fields(cls, values)
        except ValueError as error:
            raise ValueError(f"perception spec {spec!r}: {error}; accepted keys: {accepted}") from None


class Perception:
    """`observe(observation)` once per control step: the observation as this sensor reports it.

    `Perception(config, seed)`, or `Perception(noise_pos=0.005, delay_steps=1, seed=3)`. `reset()`
    starts an episode (a new delay buffer, new occlusions and appearances); without a seed the
    generators go on, so successive episodes differ and the whole run is reproducible from the
    seed given here; `reset(seed)` starts them over from `seed`. With `repeat`, every `reset()`
    starts them over from `seed`: each episode, and each method compared on it, sees the same noise."""

    def __init__(self, config: PerceptionConfig | None = None, seed: int = 0, *, repeat: bool = False, **settings: Any) -> None:
        if config is not None and settings:
            raise ValueError(f"Perception: give a PerceptionConfig or its fields ({sorted(settings)}), not both")
        self.config = config if config is not None else from_known_fields(PerceptionConfig, settings)
        self.seed, self.repeat = seed, repeat
        self._seed(seed)
        self.reset()

    def _seed(self, seed: int) -> None:
        noise, dropout, appear = np.random.SeedSequence(seed).spawn(3)
        self._noise, self._dropout, self._appear = (np.random.default_rng(s) for s in (noise, dropout, appear))

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the delayed states, every occlusion and who appears when."""
        if seed is None and self.repeat:
            seed = self.seed
        if seed is not None:
            self._seed(seed)
        self._past: deque[np.ndarray] = deque(maxlen=self.config.delay_steps + 1)
        self._hidden: np.ndarray | None = None  # (N,) calls left in each object's occlusion
        self._just_seen: np.ndarray | None = None  # (N,) an occlusion ended last call: seen this one
        self._appears: np.ndarray | None = None  # (N,) the call from which each object is seen
        self._calls = 0

    def observe(self, observation: dict[str, Any]) -> dict[str, Any]:
        """A new dict: `observation` with its "objects" (N, 4) x, y, z, tilt delayed, noisy, and NaN
        rows where an object is not seen; every other entry as given (the observation given is not
        changed)."""
        objects = np.array(observation["objects"], dtype=np.float64).reshape(-1, 4)
        self._start(len(objects))
        self._past.append(objects)
        seen = self._past[0].copy()  # delay_steps calls ago, or the episode's first
        seen = self._perturb(seen)
        seen[~self._visible(len(seen))] = np.nan
        self._calls += 1
        return {**observation, "objects": seen}

    def _start(self, n: int) -> None:
        """At an episode's first call: who appears when. Later calls must keep N."""
        if self._appears is None:
            later = self._appear.permutation(n)[: int(round(self.config.appear * n))]
            self._appears = np.zeros(n, dtype=np.int64)
            self._appears[later] = self._appear.integers(1, self.config.appear_steps + 1, size=len(later))
            self._hidden = np.zeros(n, dtype=np.int64)
            self._just_seen = np.zeros(n, dtype=bool)
        elif n != len(self._appears):
            raise ValueError(f"Perception.observe: objects has {n} rows; this episode's first had {len(self._appears)} (call reset() between episodes)")

    def _perturb(self, objects: np.ndarray) -> np.ndarray:
        """Noise on x, y, z and on the tilt (folded at 0); drawn every call, so that a setting of 0
        still advances the generator the same way (a noise level changes the values, not the stream)."""
        n = len(objects)
        position = self._noise.standard_normal((n, 3))
        tilt = self._noise.standard_normal(n)
        return misread(objects, self.config.noise_pos * position, math.radians(self.config.noise_tilt_deg) * tilt)

    def _visible(self, n: int) -> np.ndarray:
        """(N,) bool: in view this call (appeared, and not occluded)."""
        draws = self._dropout.random(n)  # one per object every call, whatever its state
        in_view = self._appears <= self._calls
        starts = in_view & (self._hidden == 0) & ~self._just_seen & (draws < self.config.dropout)
        self._hidden[starts] = self.config.dropout_steps
        hidden = self._hidden > 0
        self._just_seen = self._hidden == 1
        self._hidden[hidden] -= 1
        return in_view & ~hidden
