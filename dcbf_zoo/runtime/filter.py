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

Objects seen through a sensor (issue 24). A row of NaN is an object not seen this step (a row
only partly NaN, or infinite, is still untrusted): it keeps its place, its history goes on at its
last seen state for `hold_missing` seconds, and after that it is unknown: the barrier no longer
judges it, but while its last seen position lies within `radius` no move may bring the robot
nearer to it. An object not yet seen does not exist for the filter (`runtime.tracks`). The noise on
the objects' states is measured on those at rest; once it is above a floor, selective evaluation
looks for motion above the noise rather than above the exact-state tolerances, and objects at
rest are read along the line fitted to their window (`runtime.estimate`); noise beyond the card's
envelope is warned about once per episode. info reports `noise_pos_estimate` (m),
`noise_tilt_estimate_deg`, `n_missing` (seen before, not this step), `n_unknown` (missing longer
than `hold_missing`) and `n_unseen` (not seen yet). On exact, complete states nothing of this
changes a decision.

Inference runs on `FilterConfig.threads` torch threads (one unless told otherwise), set for the
step and restored after, so the filter neither fights a busy core nor changes the caller's setting;
on torch, as the barrier's frozen step graphs, traced when the filter is made (`barriers.torch_graphs`,
the modules' numbers to the bit; `FilterConfig.traced`).
`FilterConfig.backend = "onnxruntime"` runs the barrier's ONNX graphs instead (`barriers.onnx_graphs`);
the decisions are torch's, but for near-ties (B equal to within float error, ~1e-6). On either, a step
encodes each evaluated object once (an object at rest keeps its encoding from the step before,
`barriers.scoring`) and scores the moves nearest u first, a batch a call, until the choice is
settled (`BATCHES`): the choice scoring every candidate would make, at a fraction of the work.
"""

from __future__ import annotations

import math
from contextlib import nullcontext
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from dcbf_zoo.barriers.inference import Barrier, torch_threads
from dcbf_zoo.barriers.scoring import StepScorer
from dcbf_zoo.configs import from_known_fields
from dcbf_zoo.runtime.candidates import FALLBACKS, NEAR, TIES, candidate_actions, choose, clip_to
from dcbf_zoo.runtime.envelope import Envelope, is_close
from dcbf_zoo.runtime.envelope_watch import EnvelopeWatch
from dcbf_zoo.runtime.estimate import NoiseMeter, line_fit, moving
from dcbf_zoo.runtime.explain import explanation, nothing_evaluated
from dcbf_zoo.runtime.history import MATCH, ObjectHistory
from dcbf_zoo.runtime.inputs import geometry_of, missing_geometry, read_extras, read_input, read_inputs
from dcbf_zoo.runtime.tracks import ObjectTracks, approach, backfill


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
    ties: str = "barrier"
    """Two safe candidates equally near u_nom: the one of larger B (`barrier`), or the first in the
    grid (`grid`, the rule of cards that do not name one) (`runtime.candidates.TIES`)."""
    fallback: str = "no-retreat"
    """When no candidate meets the margin: the safest move that ends no farther from where u_nom
    would take the robot than standing still (`no-retreat`), or the safest of all (`safest`, the
    paper's and the rule of cards that do not name one) (`runtime.candidates.FALLBACKS`)."""
    hold_missing: float = 0.2
    """Seconds an object missing from the observation (a row of NaN) is carried forward at its last
    seen state; missing longer, it is unknown, and the robot may not move nearer to where it was last
    seen (`runtime.tracks`). 0.2 s is five steps of the zoo's 40 ms: a brief occlusion is bridged,
    a long one is not guessed through."""
    smooth_resting: bool = True
    """Under measured noise, the barrier reads an object at rest along the straight line fitted to
    its window, and a moving one as observed (`runtime.estimate`); False reads every object as
    observed. Exact states are never smoothed."""
    backend: str = "torch"
    """What runs the barrier: `torch`, or `onnxruntime` (its encode and score ONNX graphs, on `threads`
    threads; `pip install "dcbf_zoo[onnx]"`). A deployment choice: cards do not store it."""
    scoring: str = "nearest-first"
    """How a refused u's candidates are scored: `nearest-first`, in batches nearest u until the choice
    is settled (`BATCHES`), or `all`, u alone and then every candidate (u among them) in one call, the
    step as it was before issue 26, float for float on torch. The same choice but where two moves' B
    are equal to float error; a deployment choice, not stored in cards."""
    keep_still: bool = True
    """Keep the encodings of objects at rest from step to step (`barriers.scoring`); False encodes
    every evaluated object every step. A deployment choice, not stored in cards."""
    traced: bool = True
    """torch: run each step's encode and score as the barrier's frozen TorchScript graphs, traced at the
    first step and checked to give the modules' numbers to the bit (`barriers.torch_graphs`; a barrier
    that will not trace runs its modules); False calls the modules from Python. The same numbers, in
    less time; a deployment choice, not stored in cards."""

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
        if self.ties not in TIES:
            raise ValueError(f"FilterConfig.ties={self.ties!r}: expected one of {TIES}")
        if self.fallback not in FALLBACKS:
            raise ValueError(f"FilterConfig.fallback={self.fallback!r}: expected one of {FALLBACKS}")
        hold = self.hold_missing
        if not (isinstance(hold, (int, float)) and not isinstance(hold, bool) and math.isfinite(hold) and 0 <= hold <= 60):
            raise ValueError(f"FilterConfig.hold_missing={hold!r}: expected seconds in [0, 60]")
        if not isinstance(self.smooth_resting, bool):
            raise ValueError(f"FilterConfig.smooth_resting={self.smooth_resting!r}: expected True or False")
        if self.backend not in BACKENDS:
            raise ValueError(f"FilterConfig.backend={self.backend!r}: expected one of {BACKENDS}")
        if self.scoring not in SCORING:
            raise ValueError(f"FilterConfig.scoring={self.scoring!r}: expected one of {SCORING}")
        for name in ("keep_still", "traced"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"FilterConfig.{name}={getattr(self, name)!r}: expected True or False")

    @classmethod
    def from_card(cls, defaults: dict[str, Any], **overrides: Any) -> FilterConfig:
        """The settings a card's `filter_defaults` hold, with `overrides` (unknown override names
        refused). A card that names no choice rules was published under the paper's (`CARD_RULES`)."""
        known = {f.name for f in fields(cls)}
        return from_known_fields(cls, {**CARD_RULES, **{k: v for k, v in defaults.items() if k in known}, **overrides})

    def to_card(self) -> dict[str, Any]:
        """Every setting but the deployment's (`DEPLOYMENT`), as a card's `filter_defaults`."""
        return {k: v for k, v in asdict(self).items() if k not in DEPLOYMENT}


BACKENDS = ("torch", "onnxruntime")
SCORING = ("nearest-first", "all")
DEPLOYMENT = ("backend", "scoring", "keep_still", "traced")
"""Settings that change how fast a step is taken, not what it decides: cards do not store them."""


BATCHES = (9, 16, 32)
"""Moves scored per call when a step is decided, nearest u first: u and the 8 candidates nearest
it, then 16 more, 32, and the rest. A refused move is often settled by a candidate near it (the
latency benchmark's refused 40-bottle step scores 9 moves; a recorded 40-bottle episode's refused
steps, 25 of 66 at the median); only a fallback needs them all. The choice is the one scoring every
candidate gives, since every candidate as near u as the chosen one is scored (`_decide`). After a step
that fell back, the first batch is followed by the rest in one call: fallbacks come in runs (a robot
held in contact), and two calls cost less than four (p99 at 1 kHz on 40 bottles 1.49-1.51 against
1.58-1.64 ms, the same moves: measured side by side on the same observations)."""


APPROACH_SLACK = 1e-12
"""m: a move that brings the robot no nearer an unknown object than this (float error, in the
distances of `tracks.approach`) does not approach it."""


CARD_RULES = {"ties": "grid", "fallback": "safest"}
"""The choice rules of a card whose `filter_defaults` name none: the zoo's first cards were measured
under them, and keep behaving as they were measured."""


class SafetyFilter:
    """Filters a nominal planar action through a learned barrier composed over objects by a min.

    The barrier's question is asked at its own control period P (its card's envelope): object
    histories are kept at P from time-stamped states, and a move u commanded for a period p < P
    is judged as the robot's travel over P at that speed, u P / p, limited to the barrier's
    largest step; the returned action is scaled back to p. Called every P (the default), this is
    exactly the paper's filter. Any barrier kind that implements `barriers.inference.Barrier` filters.
    """

    def __init__(self, barrier: Barrier, config: FilterConfig | None = None, **overrides: Any) -> None:
        self.barrier = barrier
        record = getattr(barrier, "record", None)
        if config is None:
            config = FilterConfig.from_card(record.filter_defaults, **overrides) if record is not None else from_known_fields(FilterConfig, overrides)
        self.config = config
        self.envelope = Envelope.from_dict(getattr(record, "envelope", None))
        self.history_length = barrier.config.history
        self._uses_geometry = bool(getattr(barrier.config, "uses_geometry", False))
        self._objects = ObjectHistory(self.history_length, self.envelope.control_period)
        self._watch = EnvelopeWatch(self.envelope, self.config.max_step, self.config.strict)
        self._tracks = ObjectTracks(self.config.hold_missing)
        self._noise = NoiseMeter(self.history_length)
        # the barrier's questions of a step, on its backend (an onnxruntime missing is one line here)
        self._scorer = StepScorer(barrier, self.config.backend, self.config.threads, self.config.keep_still, self.config.traced)
        self._batches = BATCHES
        self.reset()

    def reset(self) -> None:
        """Forget every object's history and every envelope warning (call at the start of an episode)."""
        self._objects.reset()
        self._scorer.forget()
        self._fell_back = False  # whether the last decided step fell back (`_decide` plans its calls by it)
        self._history: np.ndarray | None = None  # (T, N, 4) the barrier's window, oldest first
        self._steps = 0
        self._measured = self.envelope.control_period
        self._watch.reset()
        self._object_geometry: np.ndarray | None = None  # (N, 3), for a barrier that reads geometry
        self._geometry_key: tuple | None = None  # (sizes, push height, geometry) last read
        self._tracks.reset()
        self._noise.reset()
        self._noise_at: float | None = None  # the time of the last observation the noise meter sampled
        self._lost = np.zeros(0, dtype=np.intp)  # unknown objects near the robot, judged by `approach`
        self._resting: np.ndarray | None = None  # (N,) read along a fitted line, under measured noise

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

    def _push(self, now: float, objects: np.ndarray, robot: np.ndarray | None = None) -> tuple[bool, float]:
        """Add this step's states (NaN rows: not seen), the robot at `robot` (None: not known);
        whether the history started over, and the period measured."""
        previous = self._objects.last_time
        if previous is None:  # the histories start over, and so does what the filter knows of each object
            self._tracks.reset()
        restarted = self._objects.push(now, self._tracks.update(now, objects))
        if restarted:
            self._noise.reset()
            self._scorer.forget()
            self._noise_at = None
        # the noise is sampled on observations one barrier period apart: a loop called faster (a 1 kHz
        # controller, a camera's frames held between updates) would otherwise see mostly repeats
        again = not restarted and abs(now - previous) <= MATCH
        if self._noise_at is None or (again and self._noise_at == previous) or now - self._noise_at >= self.envelope.control_period - MATCH:
            self._noise.update(objects, robot, self.config.radius, again=again and self._noise_at == previous)
            self._noise_at = now
        self._history = backfill(self._objects.window())
        self._steps += 1
        return restarted, self._period(now, previous)

    def _evaluated(self, robot: np.ndarray) -> np.ndarray:
        """Indices of the objects the barrier must look at this step: the known ones (seen, or held)
        near the robot or moving, then the unknown ones near it (judged by `tracks.approach` alone)."""
        h = self._history
        near = np.hypot(h[-1, :, 0] - robot[0], h[-1, :, 1] - robot[1]) <= self.config.radius
        level = self._noise.level
        if level.seen:  # motion above the measured noise, not above the exact-state tolerances
            motion = moving(h, level, self.config.motion_tolerance, self.config.tilt_tolerance_deg)
            self._resting = ~motion if self.config.smooth_resting else None
            self._reasons = (near, motion, None)  # why each was looked at, for `explain` (references, no work)
        else:
            change = h - h[0]  # every state against the window's oldest
            moved = np.hypot(change[:, :, 0], change[:, :, 1]).max(axis=0) > self.config.motion_tolerance
            tilted = np.abs(change[:, :, 3]).max(axis=0) > math.radians(self.config.tilt_tolerance_deg)
            motion, self._resting = moved | tilted, None
            self._reasons = (near, moved, tilted)
        if self._tracks.complete:
            self._lost = np.zeros(0, dtype=np.intp)
            return np.flatnonzero(near | motion)
        self._lost = np.flatnonzero(near & self._tracks.unknown)
        return np.concatenate([np.flatnonzero((near | motion) & self._tracks.known), self._lost])

    def _why(self, which: np.ndarray) -> list[str]:
        """Why each object of `which` was evaluated this step, as `_evaluated` decided: near, moved,
        tilted (exact states), moving (above the measured noise), unknown (missing too long, near)."""
        near, moved, tilted = self._reasons
        lost = set(self._lost.tolist())
        names = []
        for k in which.tolist():
            if k in lost:
                names.append("unknown")
                continue
            flags = [("near", near[k]), ("moved" if tilted is not None else "moving", moved[k]), ("tilted", tilted is not None and tilted[k])]
            names.append("+".join(n for n, hit in flags if hit) or "other")
        return names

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
            **self._perceived(),
        }
        info.update(values)
        return info

    def _perceived(self) -> dict[str, Any]:
        """What the step saw of its objects: the noise measured on them and who was missing."""
        tracks, level = self._tracks, self._noise.level
        seen = {"n_missing": 0, "n_unknown": 0, "n_unseen": 0}
        if not tracks.complete:
            unseen = tracks.unseen
            seen = {
                "n_missing": int(np.count_nonzero(~tracks.seen & ~unseen)),
                "n_unknown": int(np.count_nonzero(tracks.unknown)),
                "n_unseen": int(np.count_nonzero(unseen)),
            }
        return {"noise_pos_estimate": level.position, "noise_tilt_estimate_deg": math.degrees(level.tilt), **seen}

    def step(
        self,
        robot_xy: Any,
        objects: Any,
        u_nom: Any,
        time: float | None = None,
        sizes: Any = None,
        push_height: float | None = None,
        explain: bool = False,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """u_safe (2,) and info for this control step. robot_xy (2,); objects (N, 4) x, y, z, tilt
        (rad), N >= 0; u_nom (2,). Optional: `time` (s) of these states, from which the period is
        measured (the first call of an episode, before there is a period to measure, is taken at
        `FilterConfig.control_period` or else the barrier's); `sizes` (N, 2) radius and height (m)
        and `push_height` (m above the table), checked against the envelope. Input that cannot be
        read or trusted gives the zero action. info adds `control_period` (the one this step was
        taken at) and `envelope` (this step's ways outside the barrier's envelope; [] inside).
        `explain=True` also keeps what the step knew: the candidates, their B, the objects evaluated
        and why (`dcbf_zoo.runtime.explain`); off, the step does none of that work."""
        inputs, reason = read_inputs(robot_xy, objects, u_nom)
        known = self._known_geometry(sizes, push_height)  # the last step's, read and checked then
        if reason is None:
            reason = read_extras(time, None if known is not None else sizes, push_height, len(inputs[1]))
        if reason is None and self._uses_geometry:
            reason = missing_geometry(self.barrier.config.object_features, sizes, push_height, len(inputs[1]))
        if reason is not None:
            return np.zeros(2), self._info(untrusted=reason, history_reset=self._keep_history(objects, time))
        robot, objects, u_raw = inputs
        if known is None and self._uses_geometry:
            known = geometry_of(sizes, push_height, len(objects))
            if known is not None and type(sizes) is np.ndarray:
                self._geometry_key = (sizes.copy(), push_height, known)
        self._object_geometry = known if self._uses_geometry else None
        previous = self._objects.last_time
        restarted, period = self._push(self._stamp(time), objects, robot)
        blind = self._blind(time, previous, restarted, len(objects))
        if blind is not None:  # no time for a move, or nothing seen to judge one by: no move
            return np.zeros(2), self._info(untrusted=blind, history_reset=restarted, control_period=period)
        envelope = self._watch.check(period, u_raw, sizes, push_height, self._noise.level)
        # called faster than the barrier's period P: judge P of travel at the commanded speed
        scale = 1.0 if is_close(period, self.envelope.control_period) else max(1.0, self.envelope.control_period / period)
        u = clip_to(u_raw * scale, self.config.max_step)
        which = self._evaluated(robot)
        if len(which) == 0:
            u_safe, info = u, self._info(nominal_kept=True, history_reset=restarted)
            if explain:
                info.update(nothing_evaluated(self.config, u))
        else:
            # torch's threads are set once for the step's encoding and both scorings; onnxruntime has its own
            with torch_threads(self.config.threads) if self.config.backend == "torch" else nullcontext():
                u_safe, info = self._decide(robot, u, which, restarted, explain)
        info.update(control_period=period, envelope=envelope)
        if explain and scale != 1.0 and "candidates" in info:
            info["candidates"] = info["candidates"] / scale  # in the caller's units, as the returned move
        return (u_safe / scale if scale != 1.0 else u_safe), info

    def _blind(self, time: float | None, previous: float | None, restarted: bool, n: int) -> str | None:
        """Why this step cannot allow any move though its input was read, warned once per episode; or
        None. A time that did not advance from the last step's (within `MATCH`) leaves no time for a
        move: each call would move the robot a whole period again, and calls at one instant add up
        (50 of them moved it 0.47 m). Objects given (N > 0) of which none has ever been seen leave
        nothing to judge a move by: a perception system that reports nothing is not an empty table
        (an empty table is N = 0)."""
        reason = kind = None
        if time is not None and previous is not None and not restarted and abs(float(time) - previous) <= MATCH:
            kind = "clock"
            reason = f"time={float(time)!r} s did not advance from the last step's {previous!r} s; expected a later time (no move: no time passed)"
        elif n and self._tracks.unseen.all():
            kind = "unseen"
            reason = f"none of the {n} objects has been seen since the episode began (every row NaN); expected states of the objects seen, or N = 0 for an empty table (no move: nothing to judge one by)"
        if reason is not None:
            self._watch.notice(kind, reason)
        return reason

    def _known_geometry(self, sizes: Any, push_height: Any) -> np.ndarray | None:
        """The (N, 3) geometry of the last step that read it, when these are the same sizes array
        values and push height (a loop passes the same ones every step); else None."""
        key = self._geometry_key
        if key is None or type(sizes) is not np.ndarray or push_height != key[1] or sizes.shape != key[0].shape:
            return None
        return key[2] if np.array_equal(sizes, key[0]) else None

    def global_b(self, robot_xy: Any, actions: Any) -> np.ndarray:
        """B_global (C,) of (C, 2) actions from robot_xy, judged as the last step judged its moves
        (the objects it evaluated, their histories, the lead); inf where it evaluated none. For
        looking into a decision after it was taken (tests, tools), not for the loop itself."""
        robot, actions = np.asarray(robot_xy, float), np.atleast_2d(np.asarray(actions, float))
        which = self._evaluated(robot)
        if len(which) == 0:
            return np.full(len(actions), np.inf)
        with torch_threads(self.config.threads) if self.config.backend == "torch" else nullcontext():
            self._begin(which, robot)
            return self._scores(robot, actions).min(axis=0)

    def _keep_history(self, objects: Any, time: Any) -> bool:
        """On an untrusted step: readable object states at a readable time still extend the
        histories (a bad action or robot position says nothing against them); otherwise the step
        is missing from every history, which starts over. True when it started over."""
        table, reason = read_input(objects, "objects")
        if reason is None and read_extras(time, None, None, 0) is None:
            return self._push(self._stamp(time), table.reshape(-1, 4))[0]
        self._objects.reset()  # the next push starts the tracks and the noise over too
        return True

    def _decide(
        self, robot: np.ndarray, u: np.ndarray, which: np.ndarray, restarted: bool, explain: bool = False
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Keep u when B_global(r + (1 + lead) u) >= margin, else the nearest safe candidate (or the
        best fallback). The moves are scored nearest u first, in batches (`BATCHES`), until the
        choice is settled: a safe candidate, and every candidate as near u as it scored; every one
        when none is safe. info's `n_candidates` counts the moves scored, u included; `explain`
        scores the rest after the choice, to show them all."""
        zero, cfg = np.zeros(2), self.config
        candidates = candidate_actions(u, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
        gap = candidates - u
        distance = np.sqrt(np.add.reduce(gap * gap, axis=1))  # np.linalg.norm's arithmetic, without its checks
        order = np.argsort(distance, kind="stable")  # u itself (index 0, distance 0) first
        self._begin(which, robot)
        scores = np.empty((len(which), len(candidates)))
        done = np.zeros(len(candidates), bool)
        b = np.full(len(candidates), -np.inf)  # B_global of each move scored so far (-inf: not yet)
        untrusted = lambda: self._info(untrusted="the barrier returned a non-finite value", n_objects_evaluated=len(which), history_reset=restarted)  # noqa: E731
        # after a fallback (no safe candidate: the robot held in contact, often for many steps) the
        # rest of the grid goes in the second call rather than three: the same moves, two calls fewer
        plan = self._batches[:1] if self._fell_back else self._batches
        batches, start, b_nominal = iter(plan if cfg.scoring == "nearest-first" else (1,)), 0, None
        while True:
            stop = min(len(candidates), start + next(batches, len(candidates)))
            batch = order[start:stop]
            part = self._scores(robot, candidates[batch])
            if not np.isfinite(part).all():
                return zero, untrusted()
            least = part.min(axis=0)
            scores[:, batch], done[batch], b[batch], start = part, True, least, stop
            if b_nominal is None:  # the first batch holds u, first
                b_nominal = float(least[0])
                if b_nominal >= cfg.margin:
                    break
                if cfg.scoring == "all":  # the step as it was: every candidate, u among them, in one call
                    part = self._scores(robot, candidates)
                    if not np.isfinite(part).all():
                        return zero, untrusted()
                    scores[:], done[:], b[:], start = part, True, part.min(axis=0), len(candidates)
            if start == len(candidates):
                break
            safe = b >= cfg.margin  # moves not scored yet are -inf
            if safe.any() and distance[order[start]] > distance[safe].min() + NEAR:
                break
        n_scored = int(np.count_nonzero(done))
        if b_nominal >= cfg.margin:
            self._fell_back = False
            info = self._info(
                b_global=b_nominal,
                b_nominal=b_nominal,
                nominal_kept=True,
                binding_object=int(which[int(np.argmin(scores[:, 0]))]),
                n_objects_evaluated=len(which),
                n_candidates=n_scored,
                history_reset=restarted,
            )
            if explain:
                info.update(explanation(self.config, self._history, robot, which, u[None], scores[:, :1], 0, self._why(which)))
            return u, info
        scored = np.flatnonzero(done)  # in the grid's order, as `choose` breaks its ties
        # the lost-object rule holds in fallback too: no move nearer an unknown object near the robot
        away = None if not len(self._lost) else np.all(scores[len(which) - len(self._lost) :, scored] >= cfg.margin - APPROACH_SLACK, axis=0)
        pick, fallback = choose(candidates[scored], b[scored], u, cfg.margin, cfg.ties, cfg.fallback, distance[scored], away)
        self._fell_back = fallback
        best = int(scored[pick])
        info = self._info(
            b_global=float(b[best]),
            b_nominal=b_nominal,
            fallback=fallback,
            binding_object=int(which[int(np.argmin(scores[:, best]))]),
            n_objects_evaluated=len(which),
            n_candidates=n_scored,
            history_reset=restarted,
        )
        if explain:
            if n_scored < len(candidates):  # the rest too, for the picture: the choice is made
                rest = np.flatnonzero(~done)
                scores[:, rest] = self._scores(robot, candidates[rest])
            info.update(explanation(self.config, self._history, robot, which, candidates, scores, best, self._why(which)))
        return candidates[best], info

    def _begin(self, which: np.ndarray, robot: np.ndarray) -> None:
        """Encode the step's known evaluated objects once (`barriers.scoring`); the unknown ones at
        the end of `which` are not the barrier's to judge (`_scores` adds their rows)."""
        known = which[: len(which) - len(self._lost)]
        self._n_known = len(known)
        if len(known):
            geometry = None if self._object_geometry is None else self._object_geometry[known]
            self._scorer.begin(self._read(known), geometry, robot, known)

    def _read(self, which: np.ndarray) -> np.ndarray:
        """(T, M, 4) the window the barrier reads for the objects `which`: as observed, or, under
        measured noise, along a fitted line for those at rest."""
        window = self._history[:, which]
        resting = None if self._resting is None else self._resting[which]
        if resting is not None and resting.any():
            window[:, resting] = line_fit(window[:, resting])  # `window` is a copy (fancy indexing)
        return window

    def _scores(self, robot: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(M, C) B of every evaluated object (of the last `_begin`) for each of (C, 2) actions; the
        unknown objects' rows after (`tracks.approach`)."""
        judged = actions if self.config.lead == 0 else actions * (1.0 + self.config.lead)
        learned = self._scorer.score(judged) if self._n_known else np.zeros((0, len(judged)))
        if not len(self._lost):
            return learned
        return np.vstack([learned, approach(robot, judged, self._tracks.last[self._lost, :2], self.config.margin)])
