"""The learned safety filter (paper Sec. V-A; DESIGN §2 "Filter").

Each step: keep u_nom when B_global(f(r, u_nom)) >= 0, with f(r, u) = r + (1 + lead) u (lead 0,
the paper's f, unless the robot is known to reach further into what it pushes); otherwise score
a candidate set around u_nom (always holding u_nom and the zero action, none longer than
`max_step`) and return the safe candidate nearest to u_nom; when none is safe, return the
safest one and say so (`fallback`). B_global is the min of B over the *evaluated* objects:
those within `radius` of the robot, or whose state moved within their history by more than
a tolerance within the robot's reach. An object whose surface lies farther from the end
effector's than (1 + hold) max_step (0.26 m for the recommended barrier: its labels look 25 steps
ahead) cannot be touched by any move within the barrier's horizon, and is not asked about however
it moves (`runtime.reach`; issue 34); info's `n_out_of_reach` counts them. Each
evaluated object's history is encoded once per step and shared by every candidate; all
(object, candidate) pairs are scored in one batched call.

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

Inference runs on `Deployment.threads` torch threads (one unless told otherwise), set for the
step and restored after, so the filter neither fights a busy core nor changes the caller's setting;
on torch, as the barrier's frozen step graphs, traced when the filter is made (`barriers.torch_graphs`,
the modules' numbers to the bit; `Deployment.traced`).
`Deployment.backend = "onnxruntime"` runs the barrier's ONNX graphs instead (`barriers.onnx_graphs`);
the decisions are torch's, but for near-ties (B equal to within float error, ~1e-6). On either, a step
encodes each evaluated object once (an object at rest keeps its encoding from the step before,
`barriers.scoring`) and scores the moves nearest u first, a batch a call, until the choice is
settled (`BATCHES`): the choice scoring every candidate would make, at a fraction of the work.

The pieces: the settings (`runtime.settings`: what the card fixes, what the deployment picks), what
is known of the objects (`runtime.observed`), and the choice, a function of the scored arrays
(`runtime.candidates.decide`); this module reads a step's input and asks the barrier.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Any

import numpy as np

from dcbf_zoo.barriers.inference import Barrier, torch_threads
from dcbf_zoo.barriers.scoring import StepScorer
from dcbf_zoo.runtime.candidates import BATCHES, candidate_actions, clip_to, decide, score_nearest_first
from dcbf_zoo.runtime.envelope import Envelope, is_close
from dcbf_zoo.runtime.envelope_watch import EnvelopeWatch
from dcbf_zoo.runtime.explain import explanation, nothing_evaluated, out_of_reach_keys
from dcbf_zoo.runtime.inputs import missing_geometry, read_extras, read_input, read_inputs
from dcbf_zoo.runtime.native import NativeScorer
from dcbf_zoo.runtime.observed import ObservedObjects
from dcbf_zoo.runtime.reach import Reach
from dcbf_zoo.runtime.settings import Deployment, FilterConfig, settings
from dcbf_zoo.runtime.tracks import approach

__all__ = ["BATCHES", "Deployment", "FilterConfig", "SafetyFilter", "score_nearest_first"]

class SafetyFilter:
    """Filters a nominal planar action through a learned barrier composed over objects by a min.

    The barrier's question is asked at its own control period P (its card's envelope): object
    histories are kept at P from time-stamped states, and a move u commanded for a period p < P
    is judged as the robot's travel over P at that speed, u P / p, limited to the barrier's
    largest step; the returned action is scaled back to p. Called every P (the default), this is
    exactly the paper's filter. Any barrier kind that implements `barriers.inference.Barrier` filters.

    `config` (what the card fixes) and `deployment` (what runs the barrier) default to the card's
    `filter_defaults` with `overrides`, any setting of either type by name (`runtime.settings`).
    """

    def __init__(self, barrier: Barrier, config: FilterConfig | None = None, deployment: Deployment | None = None, **overrides: Any) -> None:
        self.barrier = barrier
        record = getattr(barrier, "record", None)
        card, picked = settings(None if record is None else record.filter_defaults, **overrides)
        self.config = card if config is None else config
        self.deployment = picked if deployment is None else deployment
        self.envelope = Envelope.from_dict(getattr(record, "envelope", None))
        self.history_length = barrier.config.history
        self._uses_geometry = bool(getattr(barrier.config, "uses_geometry", False))
        self.reach = Reach.of(self.config.max_step, None if self.envelope.radius is None else self.envelope.radius[1])
        """How far the robot can reach within the barrier's horizon (`runtime.reach`): objects beyond it are not asked about."""
        self.observed = ObservedObjects(self.config, self.history_length, self.envelope.control_period, self.reach)
        self._watch = EnvelopeWatch(self.envelope, self.config.max_step, self.config.strict)
        # the barrier's questions of a step, on its backend (an onnxruntime missing is one line here)
        d = self.deployment
        self._scorer = NativeScorer(barrier, d.keep_still) if d.backend == "native" else StepScorer(barrier, d.backend, d.threads, d.keep_still, d.traced)
        self._fell_back = False  # the parts above start fresh: `reset` is for the next episode

    def reset(self) -> None:
        """Forget every object's history and every envelope warning (call at the start of an episode)."""
        self.observed.reset()
        self._scorer.forget()
        self._fell_back = False  # whether the last decided step fell back (`_decide` plans its calls by it)
        self._watch.reset()

    def _threads(self):
        """torch's threads for the step's encoding and scorings; onnxruntime has its own."""
        return torch_threads(self.deployment.threads) if self.deployment.backend == "torch" else nullcontext()

    # -- the step ------------------------------------------------------------------------

    def _info(self, **values: Any) -> dict[str, Any]:
        info = {
            "b_global": float("inf"),
            "b_nominal": float("inf"),
            "nominal_kept": False,
            "fallback": False,
            "binding_object": -1,
            "n_objects_evaluated": 0,
            "n_out_of_reach": 0,
            "n_candidates": 0,
            "untrusted": None,
            "history_reset": False,
            "control_period": self.observed.measured if self.config.control_period is None else self.config.control_period,
            "envelope": [],
            **self.observed.perceived(),
        }
        info.update(values)
        return info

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
        seen = self.observed
        inputs, reason = read_inputs(robot_xy, objects, u_nom)
        known = seen.known_geometry(sizes, push_height)  # the last step's, read and checked then
        if reason is None:
            reason = read_extras(time, None if known is not None else sizes, push_height, len(inputs[1]))
        if reason is None and self._uses_geometry:
            reason = missing_geometry(self.barrier.config.object_features, sizes, push_height, len(inputs[1]))
        if reason is not None:
            return np.zeros(2), self._info(untrusted=reason, history_reset=self._keep_history(objects, time))
        robot, objects, u_raw = inputs
        if self._uses_geometry:
            seen.take_geometry(known, sizes, push_height, len(objects))
        previous = seen.last_time
        restarted, period = self._push(seen.stamp(time), objects, robot)
        blind = seen.blind(time, previous, restarted, len(objects))
        if blind is not None:  # no time for a move, or nothing seen to judge one by: no move, warned once per episode
            self._watch.notice(*blind)
            return np.zeros(2), self._info(untrusted=blind[1], history_reset=restarted, control_period=period)
        envelope = self._watch.check(period, u_raw, sizes, push_height, seen.noise.level)
        # called faster than the barrier's period P: judge P of travel at the commanded speed
        scale = 1.0 if is_close(period, self.envelope.control_period) else max(1.0, self.envelope.control_period / period)
        u = clip_to(u_raw * scale, self.config.max_step)
        which = self._evaluated(robot)
        if len(which) == 0:
            u_safe, info = u, self._info(nominal_kept=True, history_reset=restarted)
            if explain:
                info.update(nothing_evaluated(self.config, u))
        else:
            with self._threads():  # set once for the step's encoding and both scorings
                u_safe, info = self._decide(robot, u, which, restarted, explain)
        info.update(control_period=period, envelope=envelope, n_out_of_reach=len(seen.beyond))
        if explain and "candidates" in info:
            info.update(out_of_reach_keys(*seen.out_of_reach()))
            if scale != 1.0:
                info["candidates"] = info["candidates"] / scale  # in the caller's units, as the returned move
        return (u_safe / scale if scale != 1.0 else u_safe), info

    def global_b(self, robot_xy: Any, actions: Any) -> np.ndarray:
        """B_global (C,) of (C, 2) actions from robot_xy, judged as the last step judged its moves
        (the objects it evaluated, their histories, the lead); inf where it evaluated none. For
        looking into a decision after it was taken (tests, tools), not for the loop itself."""
        robot, actions = np.asarray(robot_xy, float), np.atleast_2d(np.asarray(actions, float))
        which = self._evaluated(robot)
        if len(which) == 0:
            return np.full(len(actions), np.inf)
        with self._threads():
            self._begin(which, robot)
            return self._scores(robot, actions).min(axis=0)

    def _push(self, now: float, objects: np.ndarray, robot: np.ndarray | None = None) -> tuple[bool, float]:
        """`ObservedObjects.push`; histories that start over forget their kept encodings too."""
        restarted, period = self.observed.push(now, objects, robot)
        if restarted:
            self._scorer.forget()
        return restarted, period

    def _keep_history(self, objects: Any, time: Any) -> bool:
        """On an untrusted step: readable object states at a readable time still extend the
        histories (a bad action or robot position says nothing against them); otherwise the step
        is missing from every history, which starts over. True when it started over."""
        table, reason = read_input(objects, "objects")
        if reason is None and read_extras(time, None, None, 0) is None:
            return self._push(self.observed.stamp(time), table.reshape(-1, 4))[0]
        self.observed.drop()
        return True

    def _evaluated(self, robot: np.ndarray) -> np.ndarray:
        """The objects the barrier must look at this step (`ObservedObjects.evaluated`)."""
        return self.observed.evaluated(robot)

    def _decide(
        self, robot: np.ndarray, u: np.ndarray, which: np.ndarray, restarted: bool, explain: bool = False
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Keep u when B_global(r + (1 + lead) u) >= margin, else the nearest safe candidate (or the
        best fallback): the moves scored nearest u first (`score_nearest_first`), the choice made of
        their scores (`candidates.decide`). info's `n_candidates` counts the moves scored, u
        included; `explain` scores the rest after the choice, to show them all."""
        cfg, n_lost = self.config, len(self.observed.lost)
        candidates = candidate_actions(u, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
        gap = candidates - u
        distance = np.sqrt(np.add.reduce(gap * gap, axis=1))  # np.linalg.norm's arithmetic, without its checks
        self._begin(which, robot)
        # after a fallback (no safe candidate: the robot held in contact, often for many steps) the
        # rest of the grid goes in the second call rather than three: the same moves, two calls fewer
        every = self.deployment.scoring == "all"
        plan = (1,) if every else BATCHES[:1] if self._fell_back else BATCHES
        scored = score_nearest_first(lambda moves: self._scores(robot, moves), candidates, distance, plan, cfg.margin, every)
        if scored is None:
            return np.zeros(2), self._info(untrusted="the barrier returned a non-finite value", n_objects_evaluated=len(which), history_reset=restarted)
        scores, b, done, b_nominal = scored
        columns = np.flatnonzero(done)  # in the grid's order, as `choose` breaks its ties
        lost = scores[len(which) - n_lost :, columns] if n_lost else None
        best, kept, fallback = decide(candidates, b, columns, distance, b_nominal, lost, cfg.margin, cfg.ties, cfg.fallback)
        self._fell_back = fallback
        info = self._info(
            b_global=b_nominal if kept else float(b[best]),
            b_nominal=b_nominal,
            nominal_kept=kept,
            fallback=fallback,
            binding_object=int(which[int(np.argmin(scores[:, best]))]),
            n_objects_evaluated=len(which),
            n_candidates=len(columns),
            history_reset=restarted,
        )
        if explain:
            info.update(self._explained(robot, which, u if kept else candidates, scores, done, best, kept))
        return (u if kept else candidates[best]), info

    def _explained(self, robot, which, moves, scores, done, best, kept) -> dict[str, Any]:
        """The explain keys of a decided step: u alone when kept, else every candidate (the rest
        scored now, for the picture: the choice is made)."""
        if kept:
            moves, scores = moves[None], scores[:, :1]
        elif not done.all():
            rest = np.flatnonzero(~done)
            scores[:, rest] = self._scores(robot, moves[rest])
        return explanation(self.config, self.observed.history, robot, which, moves, scores, best, self.observed.why(which))

    def _begin(self, which: np.ndarray, robot: np.ndarray) -> None:
        """Encode the step's known evaluated objects once (`barriers.scoring`); the unknown ones at
        the end of `which` are not the barrier's to judge (`_scores` adds their rows)."""
        known = which[: len(which) - len(self.observed.lost)]
        self._n_known = len(known)
        if len(known):
            geometry = None if self.observed.geometry is None else self.observed.geometry[known]
            self._scorer.begin(self.observed.read(known), geometry, robot, known)

    def _scores(self, robot: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(M, C) B of every evaluated object (of the last `_begin`) for each of (C, 2) actions; the
        unknown objects' rows after (`tracks.approach`)."""
        judged = actions if self.config.lead == 0 else actions * (1.0 + self.config.lead)
        learned = self._scorer.score(judged) if self._n_known else np.zeros((0, len(judged)))
        if not len(self.observed.lost):
            return learned
        return np.vstack([learned, approach(robot, judged, self.observed.lost_positions(), self.config.margin)])
