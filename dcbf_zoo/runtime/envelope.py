"""A barrier's operating envelope: the conditions its training data covered, and a clear word outside them.

A barrier answers one question: is the robot safe one control step after this move, at the
control period and speeds of its data (bottles-4: 40 ms, at most 1 cm a step, 0.25 m/s), for
objects of the sizes it saw, pushed at the heights it saw. The card states those ranges
(`BarrierRecord.envelope`); the filter adapts to what it can (the period: see
`history.ObjectHistory` and `SafetyFilter`) and, for the rest, warns once per episode with the
numbers (`EnvelopeWarning`), or raises (`EnvelopeError`) when `FilterConfig.strict` is set.

The envelope also states the perception a barrier was trained and measured at: the noise on the
object states and their delay. A card that states none was made on exact states (0). The filter
measures the noise it is given (`runtime.estimate`) and warns beyond the stated noise; a delay
cannot be told from the states themselves, so it is stated for the card, not checked.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from dcbf_zoo.runtime.estimate import POSITION_FLOOR, TILT_FLOOR

TOLERANCE = 0.05
"""Sizes and push heights within 5% of the ranges seen count as inside (float noise, a bottle of
5.1 cm against 5 cm)."""
NOISE_SLACK = 1.25
"""A measured noise within 25% of the one stated counts as inside (the estimate's own scatter, from
a few hundred samples, is about 10%)."""
SLOWEST = 2.0
"""Control periods up to twice the barrier's are adapted: its history is resampled from states
that arrive at most two trained steps apart. Slower ones are outside the envelope."""


class EnvelopeWarning(UserWarning):
    """The filter is used outside the conditions its barrier was trained in."""


class EnvelopeError(ValueError):
    """`FilterConfig.strict` and the filter is used outside its barrier's envelope."""


Range = tuple[float, float]


@dataclass(frozen=True)
class Envelope:
    control_period: float = 0.04
    """Seconds per control step of the training data."""
    max_step: float = 0.01
    """Longest move per control step in the data, m (so the top speed is max_step / control_period)."""
    radius: Range | None = None
    """Object radii (horizontal half-extent) seen in training, m; None: not recorded."""
    height: Range | None = None
    """Object heights seen in training, m; None: not recorded."""
    push_height: Range | None = None
    """Heights above the table at which the pusher met objects in training, m; None: not recorded."""
    objects: tuple[int, int] | None = None
    """Objects per training scene (the barrier composes over any number at run time)."""
    mass: Range | None = None
    """Object masses drawn in training, kg; None: not recorded (no check). Unseen by the barrier,
    which reads them from the history; `MujocoSafetyFilter` reads them from the model (or its
    `masses=`) and warns beyond this range."""
    density: Range | None = None
    """Objects per square metre of the training scenes' areas (for the card only); None: not recorded."""
    layouts: tuple[str, ...] | None = None
    """How the training scenes' objects stood (`SceneConfig.layout`; for the card only); None: not recorded."""
    noise_pos: float = 0.0
    """Std of the noise on each object coordinate (x, y, z) the barrier was trained and measured at, m; 0: exact states."""
    noise_tilt_deg: float = 0.0
    """Std of the noise on each object's tilt it was trained and measured at, degrees; 0: exact."""
    delay_steps: int = 0
    """Control steps by which its object states arrived late (for the card: the filter cannot measure it)."""

    @property
    def exact(self) -> bool:
        """Whether the barrier was trained on exact, on-time object states."""
        return self.noise_pos == 0 and self.noise_tilt_deg == 0 and self.delay_steps == 0

    @property
    def max_speed(self) -> float:
        """The top speed of the training data, m/s."""
        return self.max_step / self.control_period

    def to_dict(self) -> dict[str, Any]:
        """Every field; the card-only density and layouts only where recorded, and the perception
        only where not exact, so that envelopes written before they existed read back the same."""
        values = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        unstated = {"density": None, "layouts": None, "noise_pos": 0.0, "noise_tilt_deg": 0.0, "delay_steps": 0}
        return {k: v for k, v in values.items() if k not in unstated or v != unstated[k]}

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> Envelope:
        """From a card's `envelope` block. Cards written before envelopes were recorded hold none:
        they get the package's default scene's period and step, and no geometry ranges."""
        values = dict(values or {})
        known = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items() if k in cls.__dataclass_fields__}
        return cls(**known)

    @classmethod
    def of_dataset(cls, version) -> Envelope:
        """The envelope of a dataset version: every episode part's period, largest step, and the
        sizes, push heights and masses stored with its steps (an imported part may not know its
        masses or push heights: NaN there is left out, and a range nothing recorded is None)."""
        return cls.of_datasets([version])

    @classmethod
    def of_datasets(cls, versions) -> Envelope:
        """The envelope of several dataset versions trained on together (one control period)."""
        parts = [(v, p) for v in versions for p in v.parts if p.n_steps > 0]
        periods = {round(p.control_period, 9) for _, p in parts}
        if len(periods) != 1:
            where = ", ".join(sorted({f"{v.root}@{v.version}" for v in versions}))
            raise ValueError(f"{where}: parts of control periods {sorted(periods)} s; an envelope needs one")
        values = lambda name: np.concatenate([p.read(name).ravel() for _, p in parts])  # noqa: E731
        return cls(
            control_period=parts[0][1].control_period,
            max_step=max(p.max_step for _, p in parts),
            radius=_span(values("episodes/radius")),
            height=_span(values("episodes/height")),
            push_height=_span(values("steps/push_height")),
            objects=(min(p.n_objects for _, p in parts), max(p.n_objects for _, p in parts)),
            mass=_mass(parts),
            **_scenes(parts),
        )


def _span(values: np.ndarray) -> Range | None:
    """(min, max) of the recorded values; None when none was recorded."""
    known = values[~np.isnan(values)]
    return (float(known.min()), float(known.max())) if len(known) else None


def _mass(parts) -> Range | None:
    """The mass ranges our scenes drew from (their object kinds', or the bottle's), or the masses
    an imported part recorded."""
    ranges = [_drawn_masses(p.scene_config) if p.restorable else _span(p.read("episodes/mass")) for _, p in parts]
    ranges = [r for r in ranges if r is not None]
    return (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None


def _scenes(parts) -> dict[str, Any]:
    """The density and layouts of the parts simulated in our scenes (an imported part has neither)."""
    configs = [p.scene_config for _, p in parts if p.restorable]
    if not configs:
        return {}
    densities = [c.n_objects / (c.area[0] * c.area[1]) for c in configs]
    return {"density": (min(densities), max(densities)), "layouts": tuple(dict.fromkeys(c.layout for c in configs))}


def _drawn_masses(config) -> Range:
    if not config.kinds:
        return config.mass_range
    return (min(kind.mass[0] for kind in config.kinds), max(kind.mass[1] for kind in config.kinds))


def _outside(value: float, bounds: Range) -> bool:
    return value < bounds[0] * (1 - TOLERANCE) or value > bounds[1] * (1 + TOLERANCE)


def period_problem(envelope: Envelope, period: float | None) -> str | None:
    if period is None or period <= SLOWEST * envelope.control_period * (1 + 1e-9):
        return None
    return (
        f"control period {period * 1e3:.1f} ms is more than {SLOWEST:g}x the barrier's {envelope.control_period * 1e3:.1f} ms: "
        "its object histories would be interpolated across more than one training step"
    )


def speed_problem(envelope: Envelope, step: float, period: float) -> str | None:
    speed = step / period
    if speed <= envelope.max_speed * (1 + TOLERANCE):
        return None
    return (
        f"nominal speed {speed:.3f} m/s ({step * 100:.2f} cm per {period * 1e3:.1f} ms) exceeds the barrier's "
        f"{envelope.max_speed:.3f} m/s ({envelope.max_step * 100:g} cm per {envelope.control_period * 1e3:.1f} ms): moves are limited to it"
    )


def geometry_problem(envelope: Envelope, sizes: np.ndarray) -> str | None:
    """sizes (N, 2) radius, height in metres: every way they lie outside the sizes trained on, in
    one line (a radius and a height both outside are both named), or None."""
    found = []
    for column, name, plural, bounds in ((0, "radius", "radii", envelope.radius), (1, "height", "heights", envelope.height)):
        if bounds is None or len(sizes) == 0:
            continue
        low, high = bounds[0] * (1 - TOLERANCE), bounds[1] * (1 + TOLERANCE)
        bad = np.flatnonzero((sizes[:, column] < low) | (sizes[:, column] > high))
        if len(bad):
            i = int(bad[0])
            found.append(
                f"object {i} has {name} {sizes[i, column] * 100:.1f} cm ({len(bad)} object(s) outside); the barrier was "
                f"trained on {plural} of {_centimetres(bounds)}"
            )
    return "; ".join(found) or None


def mass_problem(envelope: Envelope, masses) -> str | None:
    """masses (N,) kg: a line naming the first object outside the masses trained on (with
    `TOLERANCE`) and how many are, or None. Masses not positive (a body the model gives no
    inertia: a marker of a robot that is not simulated) are unknown and not checked."""
    values = np.asarray(masses, dtype=np.float64).reshape(-1)
    if envelope.mass is None or len(values) == 0:
        return None
    known = np.isfinite(values) & (values > 0)
    low, high = envelope.mass[0] * (1 - TOLERANCE), envelope.mass[1] * (1 + TOLERANCE)
    bad = np.flatnonzero(known & ((values < low) | (values > high)))
    if len(bad) == 0:
        return None
    i = int(bad[0])
    trained = f"{envelope.mass[0]:g} kg" if envelope.mass[0] == envelope.mass[1] else f"{envelope.mass[0]:g}-{envelope.mass[1]:g} kg"
    return f"object {i} has mass {_grams(values[i])} ({len(bad)} object(s) outside); the barrier was trained on masses of {trained}"


def _grams(kg: float) -> str:
    return f"{kg * 1e3:.0f} g" if kg < 1 else f"{kg:.2f} kg"


def _centimetres(bounds: Range) -> str:
    return f"{bounds[0] * 100:.1f} cm" if bounds[0] == bounds[1] else f"{bounds[0] * 100:.1f}-{bounds[1] * 100:.1f} cm"


def push_height_problem(envelope: Envelope, push_height: float | None) -> str | None:
    if push_height is None or envelope.push_height is None or not _outside(push_height, envelope.push_height):
        return None
    return f"push height {push_height * 100:.1f} cm above the table; the barrier was trained at {_centimetres(envelope.push_height)}"


def noise_problem(envelope: Envelope, position: float, tilt_deg: float) -> str | None:
    """Measured noise (m std per coordinate, degrees std on the tilt) beyond what the barrier was
    trained at (with `NOISE_SLACK`), in one line naming both numbers, or None. Noise below the
    floors the filter acts on (`estimate.POSITION_FLOOR`, `TILT_FLOOR`) is not spoken of."""
    found = []
    for value, stated, unit, scale, floor in (
        (position, envelope.noise_pos, "mm", 1e3, POSITION_FLOOR),
        (tilt_deg, envelope.noise_tilt_deg, "deg", 1.0, math.degrees(TILT_FLOOR)),
    ):
        if value > max(floor, stated * NOISE_SLACK):
            what = "position" if unit == "mm" else "tilt"
            trained = f"{stated * scale:g} {unit}" if stated else "exact states"
            found.append(f"object {what} noise measured at {value * scale:.2f} {unit} (std, on objects at rest); the barrier was trained on {trained}")
    return "; ".join(found) or None


def describe(envelope: Envelope) -> list[str]:
    """The envelope as card lines."""
    cm = lambda r: f"{round(r[0] * 100, 2):g}-{round(r[1] * 100, 2):g} cm" if r[0] != r[1] else f"{round(r[0] * 100, 2):g} cm"  # noqa: E731 - to 0.1 mm
    lines = [
        f"- control period {envelope.control_period * 1e3:g} ms, at most {envelope.max_step * 100:g} cm a step "
        f"({envelope.max_speed:.2f} m/s). Called at another period the filter keeps object histories at "
        f"{envelope.control_period * 1e3:g} ms from time-stamped states; a move commanded for a shorter period is judged "
        f"as {envelope.control_period * 1e3:g} ms of travel at its speed, limited to {envelope.max_speed:.2f} m/s, and one "
        f"for a longer period by where it ends; periods above {SLOWEST * envelope.control_period * 1e3:g} ms are outside the envelope",
    ]
    if envelope.radius is not None:
        lines.append(f"- object radius {cm(envelope.radius)}, height {cm(envelope.height)}")
    if envelope.push_height is not None:
        lines.append(f"- pushed at {cm(envelope.push_height)} above the table")
    if envelope.objects is not None:
        lines.append(f"- {envelope.objects[0]}-{envelope.objects[1]} objects per training scene" if envelope.objects[0] != envelope.objects[1] else f"- {envelope.objects[0]} objects per training scene")
    if envelope.mass is not None:
        lines.append(f"- masses {envelope.mass[0]:g}-{envelope.mass[1]:g} kg (unseen by the filter; the history reveals them)")
    if envelope.layouts is not None and envelope.density is not None:
        low, high = (round(v, 1) for v in envelope.density)
        per = f"{low:g}" if low == high else f"{low:g}-{high:g}"
        lines.append(f"- layouts: {', '.join(envelope.layouts)}; {per} objects per m² (for the card: the filter does not check them)")
    if not envelope.exact:
        lines.append(
            f"- object states trained and measured with noise of {envelope.noise_pos * 1e3:g} mm (std per coordinate) and "
            f"{envelope.noise_tilt_deg:g} deg (tilt), {envelope.delay_steps} step(s) late; the filter warns when it measures "
            f"more than {NOISE_SLACK:g}x that noise on objects at rest"
        )
    lines.append(f"- outside these ranges (sizes and push heights beyond {TOLERANCE:.0%}) the filter warns once per episode; `strict=True` raises")
    return lines


def is_close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)
