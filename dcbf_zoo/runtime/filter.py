"""The learned safety filter (paper Sec. V-A; DESIGN §2 "Filter").

Each step: keep u_nom when B_global(f(r, u_nom)) >= 0, with f(r, u) = r + (1 + lead) u (lead 0,
the paper's f, unless the robot is known to reach further into what it pushes); otherwise score
a candidate set around u_nom (always holding u_nom and the zero action, none longer than
`max_step`) and return the safe candidate nearest to u_nom; when none is safe, return the
safest one and say so (`fallback`). B_global is the min of B over the *evaluated* objects:
those within `radius` of the robot, or whose state moved within their history by more than
a tolerance. Each evaluated object's history is encoded once per step and shared by every
candidate; all (object, candidate) pairs are scored in one batched call.

Anything that cannot be trusted or read (an input of the wrong shape or type, a non-finite
robot position or object state, a barrier that returns NaN) gives the zero action and, in
`info["untrusted"]`, what was wrong and what was expected; bad input never raises.

Inference runs on `FilterConfig.threads` torch threads (one unless told otherwise), set for the
step and restored after, so the filter neither fights a busy core nor changes the caller's setting.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from dcbf_zoo.configs import from_known_fields
from dcbf_zoo.runtime.envelope import (
    Envelope,
    EnvelopeError,
    EnvelopeWarning,
    geometry_problem,
    is_close,
    period_problem,
    push_height_problem,
    speed_problem,
)
from dcbf_zoo.runtime.history import MATCH, ObjectHistory


@dataclass(frozen=True)
class FilterConfig:
    """Runtime settings; `SafetyFilter` takes the barrier card's `filter_defaults` for any not given."""

    radius: float = 0.3
    """Objects whose centre is within this of the robot are evaluated, m."""
    motion_tolerance: float = 0.002
    """Objects that moved farther than this within their history are evaluated too, m."""
    tilt_tolerance_deg: float = 1.0
    """... or whose tilt changed by more than this within their history, degrees."""
    candidates: int = 64
    """Size of the candidate grid (directions x lengths) scored when u_nom is rejected."""
    lengths: int = 4
    """Step lengths in the grid, evenly spaced up to max_step; directions = candidates / lengths."""
    max_step: float = 0.01
    """Longest action, m."""
    margin: float = 0.0
    """An action is safe when B_global(f(r, u)) >= margin. 0 is the paper's test; a small positive
    margin (of the order of the robustness margin sigma) refuses the moves the barrier calls safe
    by a hair, where its errors lie."""
    lead: float = 0.0
    """The filter judges a move u by where r + (1 + lead) u would put the robot. 0 is the paper's
    f(r, u) = r + u, right for the kinematic sphere of the zoo's data and for the Panda as shipped.
    A robot that meets an object more stiffly than that sphere (a mocap body, which sinks ~10 mm
    into a bottle it slides at full speed) is further into the object for the same move; a lead
    judges the move nearer where the barrier's data would have had the sphere. Measured on the
    Panda made stiff (contact torques fed forward in full): lead 0.5 took it from 69 to 74 of 80
    validation tasks safely to the goal (`benchmarks/panda_lead.py --contact-feedforward 1`)."""
    threads: int = 1
    """Torch threads for the barrier's inference, set for each step and restored after. At the
    filter's batch sizes more threads gain little on idle cores, and with a core busy they cost
    stalls: at N = 40 on two cores one thread's 95th-percentile step is about a third of two's
    (`python benchmarks/filter_latency.py --busy-core`)."""
    control_period: float | None = None
    """Seconds between calls of `step`. None: measured from the `time` each step is given, or,
    without one, taken to be the barrier's own (its card's envelope)."""
    strict: bool = False
    """Raise `EnvelopeError` when used outside the barrier's envelope, instead of warning once per episode."""

    def __post_init__(self) -> None:
        if not (isinstance(self.margin, (int, float)) and math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"FilterConfig.margin={self.margin!r}: expected a non-negative number")
        if not (isinstance(self.lead, (int, float)) and math.isfinite(self.lead) and 0 <= self.lead <= 5):
            raise ValueError(f"FilterConfig.lead={self.lead!r}: expected a number in [0, 5] (a fraction of the move)")
        for name in ("radius", "motion_tolerance", "tilt_tolerance_deg", "max_step"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"FilterConfig.{name}={value!r}: expected a positive number")
        if not (isinstance(self.lengths, int) and self.lengths >= 1):
            raise ValueError(f"FilterConfig.lengths={self.lengths!r}: expected an integer >= 1")
        if not (isinstance(self.candidates, int) and self.candidates >= self.lengths and self.candidates % self.lengths == 0):
            raise ValueError(f"FilterConfig.candidates={self.candidates!r}: expected a multiple of lengths={self.lengths}")
        if not (isinstance(self.threads, int) and not isinstance(self.threads, bool) and self.threads >= 1):
            raise ValueError(f"FilterConfig.threads={self.threads!r}: expected an integer >= 1")
        period = self.control_period
        if period is not None and not (isinstance(period, (int, float)) and math.isfinite(period) and 1e-4 <= period <= 10):
            raise ValueError(f"FilterConfig.control_period={period!r}: expected None or seconds in [0.0001, 10]")
        if not isinstance(self.strict, bool):
            raise ValueError(f"FilterConfig.strict={self.strict!r}: expected True or False")

    @classmethod
    def from_card(cls, defaults: dict[str, Any], **overrides: Any) -> FilterConfig:
        """The settings a card's `filter_defaults` hold, with `overrides` (unknown override names refused)."""
        known = {f.name for f in fields(cls)}
        return from_known_fields(cls, {**{k: v for k, v in defaults.items() if k in known}, **overrides})

    def to_card(self) -> dict[str, Any]:
        """Every setting, as a card's `filter_defaults`."""
        return asdict(self)


BOUND = 1e4
"""Inputs beyond this many metres are treated as corrupt (they would also overflow float32)."""


def _plausible(values: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(values)) and np.all(np.abs(values) <= BOUND))


ROBOT_LAYOUT = "(2,): the end effector's planar x, y in metres"
ACTION_LAYOUT = "(2,): a planar step in metres"
OBJECTS_LAYOUT = "(N, 4): x, y, z, tilt per object"


def _is_pair(shape: tuple[int, ...]) -> bool:
    return shape == (2,)


def _is_object_table(shape: tuple[int, ...]) -> bool:
    # (0,) is how `[]` and an empty array arrive: no objects, which is valid
    return (len(shape) == 2 and shape[1] == 4) or shape == (0,)


def read_array(value: Any, name: str, shape_ok: Callable[[tuple[int, ...]], bool], layout: str) -> tuple[np.ndarray | None, str | None]:
    """`value` as a float64 array when it is real numbers of an accepted shape; else None and why."""
    try:
        array = np.asarray(value)
    except Exception as error:  # ragged sequences and objects numpy cannot convert: a reason, not a crash
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        return None, f"{name} cannot be read as one array ({reason}); expected {layout}"
    if array.dtype.kind not in "iuf":  # bools, complex, strings, objects: not coordinates
        return None, f"{name} has dtype {array.dtype}; expected real numbers of shape {layout}"
    if not shape_ok(array.shape):
        return None, f"{name} has shape {array.shape}; expected {layout}"
    return array.astype(np.float64), None


INPUTS = {
    "robot_xy": (_is_pair, ROBOT_LAYOUT, f"robot position is not a finite (2,) vector within {BOUND:g} m"),
    "objects": (_is_object_table, OBJECTS_LAYOUT, f"an object state is not finite or lies beyond {BOUND:g} m"),
    "u_nom": (_is_pair, ACTION_LAYOUT, f"nominal action is not a finite (2,) vector within {BOUND:g} m"),
}
"""Each input of a step, by name: its accepted shapes, its layout, and the reason given when it is out of bounds."""


def read_input(value: Any, name: str) -> tuple[np.ndarray | None, str | None]:
    """The step input `name` as a float64 array and None, or None and why it cannot be read or trusted."""
    shape_ok, layout, implausible = INPUTS[name]
    array, reason = read_array(value, name, shape_ok, layout)
    if reason is None and not _plausible(array):
        return None, implausible
    return array, reason


def read_inputs(robot_xy: Any, objects: Any, u_nom: Any) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray] | None, str | None]:
    """(robot (2,), objects (N, 4), u_nom (2,)) as float64 arrays and None; or None and the first
    reason one of them cannot be read or trusted."""
    arrays = []
    for value, name in zip((robot_xy, objects, u_nom), INPUTS):
        array, reason = read_input(value, name)
        if reason is not None:
            return None, reason
        arrays.append(array)
    robot, table, u = arrays
    return (robot, table.reshape(-1, 4), u), None


def _read_extras(time: Any, sizes: Any, push_height: Any, n_objects: int) -> str | None:
    """Why the optional inputs of a step cannot be read, or None."""
    for name, value in (("time", time), ("push_height", push_height)):
        if value is not None and not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)):
            return f"{name}={value!r}; expected a finite number of {'seconds' if name == 'time' else 'metres'}"
    if sizes is not None:
        array, reason = read_array(sizes, "sizes", lambda shape: shape == (n_objects, 2) or (n_objects == 0 and shape == (0,)), f"({n_objects}, 2): radius, height per object")
        if reason is not None:
            return reason
        if not (np.all(np.isfinite(array)) and np.all(array >= 0) and np.all(array <= BOUND)):
            return f"sizes must be finite, non-negative metres; expected ({n_objects}, 2): radius, height per object"
    return None


@contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the block on `threads` torch threads, then restore the caller's count.

    The count is process-wide in torch, so torch work on another Python thread during the block
    runs on this count too."""
    import torch

    before = torch.get_num_threads()
    if before == threads:  # the common case, nested calls included: nothing to set or restore
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def clip_to(u: np.ndarray, max_step: float) -> np.ndarray:
    """Scale (..., 2) actions down to length max_step where longer."""
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return u * np.minimum(1.0, max_step / np.maximum(norm, 1e-12))


def candidate_actions(u_nom: np.ndarray, directions: int, lengths: int, max_step: float) -> np.ndarray:
    """(C, 2) candidates: u_nom, the zero action, then a grid of `directions` headings (the first
    along u_nom) times `lengths` step lengths up to max_step. C = 2 + directions * lengths."""
    heading = math.atan2(u_nom[1], u_nom[0]) if np.any(u_nom) else 0.0
    angles = heading + np.arange(directions) * (2 * np.pi / directions)
    steps = max_step * np.arange(1, lengths + 1) / lengths
    grid = (steps[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)[:, None, :]).reshape(-1, 2)
    return np.vstack([u_nom[None], np.zeros((1, 2)), grid])


def choose(candidates: np.ndarray, b: np.ndarray, u_nom: np.ndarray, margin: float = 0.0) -> tuple[int, bool]:
    """Index of the safe candidate (b >= margin) nearest u_nom, or of the safest one; and whether it fell back.

    candidates (C, 2), b (C,) global barrier values."""
    safe = b >= margin
    if np.any(safe):
        distance = np.where(safe, np.linalg.norm(candidates - u_nom, axis=1), np.inf)
        return int(np.argmin(distance)), False
    return int(np.argmax(b)), True


class SafetyFilter:
    """Filters a nominal planar action through a learned barrier composed over objects by a min.

    The barrier's question is asked at its own control period P (its card's envelope): object
    histories are kept at P from time-stamped states, and a move u commanded for a period p < P
    is judged as the robot's travel over P at that speed, u P / p, limited to the barrier's
    largest step; the returned action is scaled back to p. Called every P (the default), this is
    exactly the paper's filter.
    """

    def __init__(self, barrier, config: FilterConfig | None = None, **overrides: Any) -> None:
        self.barrier = barrier
        record = getattr(barrier, "record", None)
        defaults = record.filter_defaults if record is not None else {}
        self.config = config or FilterConfig.from_card(defaults, **overrides)
        self.envelope = Envelope.from_dict(getattr(record, "envelope", None))
        self.history_length = barrier.config.history
        self._uses_geometry = bool(getattr(barrier.config, "uses_geometry", False))
        self._objects = ObjectHistory(self.history_length, self.envelope.control_period)
        self.reset()

    def reset(self) -> None:
        """Forget every object's history and every envelope warning (call at the start of an episode)."""
        self._objects.reset()
        self._history: np.ndarray | None = None  # (T, N, 4) the barrier's window, oldest first
        self._steps = 0
        self._measured = self.envelope.control_period
        self._warned: set[str] = set()
        self._checked_period, self._checked_step = -1.0, -1.0  # a period and step length found inside
        self._sizes_seen: np.ndarray | None = None
        self._object_geometry: np.ndarray | None = None
        self._sizes_verdict: str | None = None

    # -- history and period --------------------------------------------------------------

    def _stamp(self, time: float | None) -> float:
        """This step's time: given, or counted in steps of the configured (else the barrier's) period."""
        if time is not None:
            return float(time)
        return self._steps * (self.config.control_period or self.envelope.control_period)

    def _period(self, now: float, previous: float | None) -> float:
        """The period this step is called at: configured, measured from the stamps (the last one
        measured when called again at the same moment; the barrier's at an episode's first step
        or when the clock went back), or the barrier's."""
        if self.config.control_period is not None:
            return self.config.control_period
        if previous is None or now < previous - MATCH:
            self._measured = self.envelope.control_period
        elif now - previous > MATCH:  # also when objects appeared or vanished: the clock still tells
            self._measured = now - previous
        return self._measured

    def _push(self, now: float, objects: np.ndarray) -> tuple[bool, float]:
        """Add this step's states; whether the history started over, and the period measured."""
        previous = self._objects.last_time
        restarted = self._objects.push(now, objects)
        self._history = self._objects.window()
        self._steps += 1
        return restarted, self._period(now, previous)

    def _evaluated(self, robot: np.ndarray) -> np.ndarray:
        """Indices of the objects the barrier must look at this step."""
        h = self._history
        near = np.hypot(h[-1, :, 0] - robot[0], h[-1, :, 1] - robot[1]) <= self.config.radius
        moved = np.max(np.hypot(h[:, :, 0] - h[0, :, 0], h[:, :, 1] - h[0, :, 1]), axis=0) > self.config.motion_tolerance
        tilted = np.max(np.abs(h[:, :, 3] - h[0, :, 3]), axis=0) > math.radians(self.config.tilt_tolerance_deg)
        return np.flatnonzero(near | moved | tilted)

    # -- the step ------------------------------------------------------------------------

    def _info(self, **values: Any) -> dict[str, Any]:
        info = {
            "b_global": float("inf"),
            "b_nominal": float("inf"),
            "nominal_kept": False,
            "fallback": False,
            "binding_object": -1,
            "n_objects_evaluated": 0,
            "n_candidates": 0,
            "untrusted": None,
            "history_reset": False,
            "control_period": self._measured if self.config.control_period is None else self.config.control_period,
            "envelope": [],
        }
        info.update(values)
        return info

    def step(
        self, robot_xy: Any, objects: Any, u_nom: Any, time: float | None = None, sizes: Any = None, push_height: float | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """u_safe (2,) and info for this control step. robot_xy (2,); objects (N, 4) x, y, z, tilt
        (rad), N >= 0; u_nom (2,). Optional: `time` (s) of these states, from which the period is
        measured (the first call of an episode, before there is a period to measure, is taken at
        `FilterConfig.control_period` or else the barrier's); `sizes` (N, 2) radius and height (m)
        and `push_height` (m above the table), checked against the envelope. Input that cannot be
        read or trusted gives the zero action. info adds `control_period` (the one this step was
        taken at) and `envelope` (this step's ways outside the barrier's envelope; [] inside)."""
        inputs, reason = read_inputs(robot_xy, objects, u_nom)
        if reason is None:
            reason = _read_extras(time, sizes, push_height, len(inputs[1])) or self._missing_geometry(sizes, push_height, len(inputs[1]))
        if reason is not None:
            return np.zeros(2), self._info(untrusted=reason, history_reset=self._keep_history(objects, time))
        robot, objects, u_raw = inputs
        self._object_geometry = self._geometry_of(sizes, push_height, len(objects))
        restarted, period = self._push(self._stamp(time), objects)
        envelope = self._check_envelope(period, u_raw, sizes, push_height)
        # called faster than the barrier's period P: judge P of travel at the commanded speed
        scale = 1.0 if is_close(period, self.envelope.control_period) else max(1.0, self.envelope.control_period / period)
        u = clip_to(u_raw * scale, self.config.max_step)
        which = self._evaluated(robot)
        if len(which) == 0:
            u_safe, info = u, self._info(nominal_kept=True, history_reset=restarted)
        else:
            with torch_threads(self.config.threads):  # set once for the step's encoding and both scorings
                u_safe, info = self._decide(robot, u, which, restarted)
        info.update(control_period=period, envelope=envelope)
        return (u_safe / scale if scale != 1.0 else u_safe), info

    def global_b(self, robot_xy: Any, actions: Any) -> np.ndarray:
        """B_global (C,) of (C, 2) actions from robot_xy, judged as the last step judged its moves
        (the objects it evaluated, their histories, the lead); inf where it evaluated none. For
        looking into a decision after it was taken (tests, tools), not for the loop itself."""
        robot, actions = np.asarray(robot_xy, float), np.atleast_2d(np.asarray(actions, float))
        which = self._evaluated(robot)
        if len(which) == 0:
            return np.full(len(actions), np.inf)
        with torch_threads(self.config.threads):
            encoding, origin = self._encode(which)
            return self._score(encoding, origin, robot, actions).min(axis=0)

    def _missing_geometry(self, sizes: Any, push_height: float | None, n: int) -> str | None:
        """Why a barrier that reads each object's geometry cannot judge this step, or None: a
        missing input is untrusted input, so the step gives the zero action rather than raising.
        With no objects there is nothing to judge, and nothing is missing."""
        if not self._uses_geometry or n == 0 or (sizes is not None and push_height is not None):
            return None
        missing = " and ".join(name for name, value in (("sizes", sizes), ("push_height", push_height)) if value is None)
        return (
            f"{missing} not given; this barrier reads each object's geometry (features {tuple(self.barrier.config.object_features)}): "
            "expected sizes=(N, 2) radius and height (m) and push_height (m above the table)"
        )

    def _geometry_of(self, sizes: Any, push_height: float | None, n: int) -> np.ndarray | None:
        """(N, 3) radius, height and push height of each object, for a barrier that reads them
        (None without objects: there is nothing to encode)."""
        if not self._uses_geometry or n == 0:
            return None
        geometry = np.empty((n, 3), np.float32)
        geometry[:, :2] = np.asarray(sizes, dtype=np.float64).reshape(n, 2)
        geometry[:, 2] = float(push_height)
        return geometry

    def _geometry(self, sizes: np.ndarray) -> str | None:
        """The sizes' verdict, kept while the same sizes come back (they rarely change in an episode)."""
        if self._sizes_seen is None or self._sizes_seen.shape != sizes.shape or not np.array_equal(self._sizes_seen, sizes):
            self._sizes_seen, self._sizes_verdict = sizes.copy(), geometry_problem(self.envelope, sizes)
        return self._sizes_verdict

    def _keep_history(self, objects: Any, time: Any) -> bool:
        """On an untrusted step: readable object states at a readable time still extend the
        histories (a bad action or robot position says nothing against them); otherwise the step
        is missing from every history, which starts over. True when it started over."""
        table, reason = read_input(objects, "objects")
        if reason is None and _read_extras(time, None, None, 0) is None:
            return self._push(self._stamp(time), table.reshape(-1, 4))[0]
        self._objects.reset()
        return True

    def _check_envelope(self, period: float, u: np.ndarray, sizes: Any, push_height: float | None) -> list[str]:
        """This step's ways outside the envelope; each kind warned once per episode (or raised when strict).

        The speed is the commanded step as the filter takes it (clipped to its largest step, as
        at any period) per period: at the barrier's period a longer command is only clipped."""
        step = min(math.hypot(float(u[0]), float(u[1])), self.config.max_step)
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
        problems = {kind: text for kind, text in found.items() if text}
        for kind, text in problems.items():
            if self.config.strict:
                raise EnvelopeError(f"outside the barrier's envelope: {text}")
            if kind not in self._warned:
                self._warned.add(kind)
                warnings.warn(f"dcbf_zoo filter outside the barrier's envelope: {text}", EnvelopeWarning, stacklevel=3)
        return list(problems.values())

    def _decide(self, robot: np.ndarray, u: np.ndarray, which: np.ndarray, restarted: bool) -> tuple[np.ndarray, dict[str, Any]]:
        """Keep u when B_global(r + (1 + lead) u) >= margin, else the nearest safe candidate (or the safest)."""
        zero = np.zeros(2)
        encoding, origin = self._encode(which)  # once per step, shared by every candidate
        scores = self._score(encoding, origin, robot, u[None])  # (M, 1)
        if not np.all(np.isfinite(scores)):
            return zero, self._info(untrusted="the barrier returned a non-finite value", n_objects_evaluated=len(which), history_reset=restarted)
        b_nominal = float(scores.min())
        if b_nominal >= self.config.margin:
            return u, self._info(
                b_global=b_nominal,
                b_nominal=b_nominal,
                nominal_kept=True,
                binding_object=int(which[int(np.argmin(scores[:, 0]))]),
                n_objects_evaluated=len(which),
                n_candidates=1,
                history_reset=restarted,
            )
        cfg = self.config
        candidates = candidate_actions(u, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
        scores = self._score(encoding, origin, robot, candidates)  # (M, C), one batched call
        if not np.all(np.isfinite(scores)):
            return zero, self._info(untrusted="the barrier returned a non-finite value", n_objects_evaluated=len(which), history_reset=restarted)
        b = scores.min(axis=0)
        best, fallback = choose(candidates, b, u, cfg.margin)
        return candidates[best], self._info(
            b_global=float(b[best]),
            b_nominal=b_nominal,
            fallback=fallback,
            binding_object=int(which[int(np.argmin(scores[:, best]))]),
            n_objects_evaluated=len(which),
            n_candidates=len(candidates),
            history_reset=restarted,
        )

    def _encode(self, which: np.ndarray):
        geometry = None if self._object_geometry is None else self._object_geometry[which]
        return encode_window(self.barrier, self._history[:, which], self.config.threads, geometry)

    def _score(self, encoding, origin: np.ndarray, robot: np.ndarray, actions: np.ndarray) -> np.ndarray:
        judged = actions if self.config.lead == 0 else actions * (1.0 + self.config.lead)
        return score_actions(self.barrier, encoding, origin, robot, judged, self.config.threads)


def encode_window(barrier, window: np.ndarray, threads: int = 1, geometry: np.ndarray | None = None):
    """Encodings (M, E) of M objects' histories `window` (T, M, 4), oldest first, each in the frame
    of its oldest planar position; and those origins (M, 2). `geometry` (M, 3) radius, height and
    push height, for a barrier that reads them. Runs on `threads` torch threads."""
    import torch

    hist = np.ascontiguousarray(window.transpose(1, 0, 2), dtype=np.float32)  # (M, T, 4)
    origin = hist[:, 0, :2].copy()
    hist[:, :, :2] -= origin[:, None, :]
    with torch_threads(threads), torch.inference_mode():
        if geometry is None:
            return barrier.encode(torch.from_numpy(hist)), origin
        return barrier.encode(torch.from_numpy(hist), torch.from_numpy(np.asarray(geometry, np.float32))), origin


def score_actions(barrier, encoding, origin: np.ndarray, robot: np.ndarray, actions: np.ndarray, threads: int = 1) -> np.ndarray:
    """B of every (object, action) pair, the robot at r + action in each object's frame: (M, C).
    Runs on `threads` torch threads."""
    import torch

    robots = (robot[None, None, :] + actions[None, :, :] - origin[:, None, :]).astype(np.float32)
    with torch_threads(threads), torch.inference_mode():
        return barrier.score(encoding, torch.from_numpy(robots)).numpy().astype(np.float64)


def global_barrier(barrier, window: np.ndarray, robot: np.ndarray, actions: np.ndarray, threads: int = 1, geometry: np.ndarray | None = None) -> np.ndarray:
    """B_global(r + u) = min over the window's objects, for each of (C, 2) actions: (C,)."""
    if window.shape[1] == 0:
        return np.full(len(actions), np.inf)
    with torch_threads(threads):
        encoding, origin = encode_window(barrier, window, threads, geometry)
        return score_actions(barrier, encoding, origin, robot, actions, threads).min(axis=0)
