"""`dcbf explain`: an episode's story, told from what the filter knew at every step.

A `Story` is an episode's decisions, each explained (`SafetyFilter.step(..., explain=True)`),
with the states they were taken in. It comes from one of three places:

- a benchmark task (`story_of_task`): Do Nothing behind the filter, closed loop, on the seeded
  scene; the filter's moves drive the robot;
- a stored dataset episode (`story_of_dataset`), or a user's recorded states
  (`story_of_recording`, `dcbf_zoo.evaluation.recorded_steps`): the states are replayed as they
  happened and the filter is asked, at each step, what it would have done with the move made
  (open loop: its answers change nothing that follows).

`summarise` reads the story: each frozen spell (a run of steps in which the filter held the
robot: its move under a tenth of the nominal's), which object bound it and how far below the
margin the best move was; each run of fallbacks (no candidate met the margin); each tip, with
the decisions before it. `format_summary` prints it; `explain_plot` draws it.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.evaluation.closed_loop import scene_filter
from dcbf_zoo.evaluation.recorded_steps import RecordedSteps
from dcbf_zoo.rollout.episode import EpisodeResult, run_episode
from dcbf_zoo.runtime.explain import Explaining
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.wrappers import FilteredController
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG

FROZEN_FRACTION = 0.1
"""A step is frozen when the filter's move is shorter than this fraction of the nominal's."""
STILL = 1e-4
"""A nominal move shorter than this (m) asks to stand still: the filter cannot freeze it."""


@dataclass(frozen=True)
class ExplainConfig:
    """What `dcbf explain` reports."""

    min_frozen_steps: int = 5
    """A frozen spell is at least this many steps in a row in which the filter's move was under a
    tenth of the nominal's (shorter runs are only counted)."""
    steps_before_tip: int = 8
    """How many decisions before each tip the summary lists."""
    most_listed: int = 10
    """At most this many frozen spells and runs of fallbacks are listed one by one."""

    def __post_init__(self) -> None:
        for name, least in (("min_frozen_steps", 1), ("steps_before_tip", 0), ("most_listed", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"ExplainConfig.{name}={value!r}: expected a whole number >= {least}")


@dataclass
class Story:
    """One episode's decisions (T steps), each with what the filter knew, and the states they were
    taken in (S = T states, or T + 1 when the state after the last move is known)."""

    title: str
    period: float
    """Seconds per step."""
    robot: np.ndarray
    """(S, 2) the end effector at each state."""
    objects: np.ndarray
    """(S, N, 4) x, y, z, tilt (rad) of each object at each state."""
    nominal: np.ndarray
    """(T, 2) the move the filter was asked about at each step."""
    chosen: np.ndarray
    """(T, 2) the move it returned."""
    infos: list[dict[str, Any]]
    """(T) the filter's info at each step, explained (`dcbf_zoo.runtime.explain`)."""
    margin: float
    closed_loop: bool
    """Whether the filter's moves drove the robot (a task), or it was only asked (a replay)."""
    sizes: np.ndarray | None = None
    """(N, 2) radius and height of each object, m, where known."""
    push_height: float | None = None
    goal: np.ndarray | None = None
    result: EpisodeResult | None = None
    scene: dict[str, Any] = field(default_factory=dict)
    """For pictures of the package's own scenes: config, spec, task, MuJoCo states, pusher."""

    def __post_init__(self) -> None:
        steps, states = len(self.infos), len(self.objects)
        if len(self.nominal) != steps or len(self.chosen) != steps or states not in (steps, steps + 1) or len(self.robot) != states:
            raise ValueError(
                f"Story {self.title!r}: {steps} infos, {len(self.nominal)} nominal and {len(self.chosen)} chosen moves, "
                f"{len(self.robot)} robot positions and {states} object states; expected T of each move and T or T + 1 states"
            )

    @property
    def steps(self) -> int:
        return len(self.infos)

    def column(self, key: str, missing: float = np.nan) -> np.ndarray:
        """(T,) one number of every step's info (`missing` where a step lacks it)."""
        return np.array([float(info.get(key, missing)) for info in self.infos])

    @property
    def frozen(self) -> np.ndarray:
        """(T,) bool: the filter held the robot (its move under a tenth of a nominal move that was rejected)."""
        asked = np.hypot(self.nominal[:, 0], self.nominal[:, 1])
        given = np.hypot(self.chosen[:, 0], self.chosen[:, 1])
        kept = np.array([bool(info.get("nominal_kept", False)) for info in self.infos], dtype=bool)
        return (asked > STILL) & (given < FROZEN_FRACTION * asked) & ~kept

    def tips(self) -> list[tuple[int, int]]:
        """(object, first state at which its tilt reached 15 deg) for each object that tipped, in time order."""
        over = self.objects[:, :, 3] >= math.radians(SAFETY_THRESHOLD_DEG)
        tipped = np.flatnonzero(over.any(axis=0))
        return sorted(((int(i), int(np.argmax(over[:, i]))) for i in tipped), key=lambda pair: (pair[1], pair[0]))


# -- where stories come from ---------------------------------------------------------------


def story_of_task(
    barrier, config: SceneConfig, seed: int, robot: str = "sphere", margin: float | None = None, title: str | None = None
) -> Story:
    """Do Nothing behind `barrier` (its card's margin unless `margin` is given), closed loop, on the
    task of `seed`, pushed by `robot`, every step explained."""
    settings = {} if margin is None else {"margin": margin}
    safety = Explaining(scene_filter(barrier, config, **settings))
    result, record = run_episode(config, seed, FilteredController(DoNothing(config.max_step), safety, name="dcbf"), robot=robot)
    spec = record.spec
    return Story(
        title=title or f"{config.n_objects} objects, seed {seed}",
        period=config.control_period,
        robot=record.robot,
        objects=record.objects,
        nominal=np.array(safety.nominal).reshape(-1, 2),
        chosen=record.actions,
        infos=safety.infos,
        margin=float(safety.config.margin),
        closed_loop=True,
        sizes=np.column_stack([spec.radius, spec.height]),
        push_height=float(config.ee_height),
        goal=record.task.goal,
        result=result,
        scene={"config": config, "spec": spec, "task": record.task, "states": record.states, "pusher": robot},
    )


def replay(barrier, steps: RecordedSteps, title: str, margin: float | None = None, **settings: Any) -> Story:
    """Ask `barrier`'s filter, at each recorded step, what it would do with the move made there
    (open loop: the states are the recorded ones, whatever it answers)."""
    if margin is not None:
        settings["margin"] = margin
    if steps.time is None and "control_period" not in settings:
        settings["control_period"] = steps.control_period
    safety = Explaining(SafetyFilter(barrier, **settings))
    safety.reset()
    chosen = []
    for t in range(steps.n_steps):
        u, _ = safety.step(
            steps.robot[t], steps.objects[t], steps.nominal[t],
            time=None if steps.time is None else float(steps.time[t]), sizes=steps.sizes, push_height=steps.push_height,
        )
        chosen.append(u)
    return Story(
        title=title,
        period=steps.period,
        robot=steps.robot,
        objects=steps.objects,
        nominal=steps.nominal,
        chosen=np.array(chosen).reshape(-1, 2),
        infos=safety.infos,
        margin=float(safety.config.margin),
        closed_loop=False,
        sizes=steps.sizes,
        push_height=steps.push_height,
        goal=steps.goal,
    )


def story_of_recording(barrier, steps: RecordedSteps, title: str, margin: float | None = None) -> Story:
    """A user's recorded states (`recorded_steps.read_recorded`), replayed through the filter."""
    return replay(barrier, steps, title, margin)


def story_of_dataset(barrier, dataset, episode: int, part: str = "base", version: str | None = None, margin: float | None = None) -> Story:
    """Episode `episode` of part `part` of a stored dataset, replayed through the filter with the
    moves its policy made as the nominal ones."""
    opened = open_dataset(dataset, version)
    stored = opened.part(part)
    if not 0 <= episode < stored.n_episodes:
        raise ValueError(f"episode {episode}: part {part} of {opened.root} has episodes 0 to {stored.n_episodes - 1}")
    rows = stored.episode_rows(episode)
    push = stored.read("steps/push_height")[rows]
    sizes = np.column_stack([stored.read("episodes/radius")[episode], stored.read("episodes/height")[episode]])
    steps = RecordedSteps(
        robot=stored.robot(rows),
        nominal=stored.actions(rows),
        objects=stored.objects(rows),
        control_period=stored.control_period,
        sizes=sizes if np.all(np.isfinite(sizes)) else None,
        push_height=float(push[0]) if len(push) and np.isfinite(push[0]) else None,
        goal=stored.task(episode).goal,
    )
    producer = stored.entry.get("producer", {})
    story = replay(barrier, steps, f"{opened.name}@{part} episode {episode} ({producer.get('name') or producer.get('type') or '?'})", margin)
    if stored.restorable:
        story.scene = {
            "config": stored.scene_config, "spec": stored.scene_spec(episode), "task": stored.task(episode),
            "states": stored.sim_states(rows), "pusher": "sphere",
        }
    return story


# -- reading a story ---------------------------------------------------------------------


@dataclass(frozen=True)
class Spell:
    """A run of steps `start` .. `start + length - 1` of one kind (frozen, or fallbacks)."""

    start: int
    length: int
    where: tuple[float, float]
    """The robot at the spell's first step."""
    binding: int
    """The object that bound most of its steps (-1: none was evaluated)."""
    binding_distance: float
    """From the robot to that object's centre at the first step, m."""
    shortfall: float
    """Median over the spell of margin - B of the best candidate that makes way along the nominal
    move (positive: below the margin, so the filter would not take it)."""
    closest: float
    """The smallest such shortfall in the spell."""
    best_b: float
    """Median over the spell of the best candidate's B (moving or not)."""


@dataclass(frozen=True)
class TipReport:
    """An object that tipped, and the decisions before it."""

    obj: int
    state: int
    """The first state at which its tilt reached 15 deg."""
    before: list[dict[str, Any]]
    """One row per decision before it: step, what the filter did, B of the nominal and the chosen move,
    the binding object, this object's B under the chosen move (None: not evaluated) and its distance."""


@dataclass(frozen=True)
class Summary:
    story: Story
    spells: list[Spell]
    short_frozen: int
    """Frozen steps in runs shorter than a spell."""
    fallbacks: list[Spell]
    tips: list[TipReport]
    config: ExplainConfig


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of each run of True in (T,) bools."""
    edges = np.diff(np.r_[0, flags.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b - a)) for a, b in zip(starts, stops)]


def _best_onward(info: dict[str, Any], nominal: np.ndarray) -> float:
    """B of the best candidate that makes way along the nominal move (2,) (-inf where none was scored):
    what the robot would have needed to meet the margin to go on rather than stand."""
    candidates, b = info.get("candidates"), info.get("candidate_b")
    if candidates is None or len(candidates) == 0:
        return -math.inf
    onward = candidates @ nominal > 1e-12
    return float(np.max(b[onward])) if np.any(onward) else -math.inf


def _spell(story: Story, start: int, length: int) -> Spell:
    infos = story.infos[start : start + length]
    bound = Counter(int(info.get("binding_object", -1)) for info in infos if int(info.get("binding_object", -1)) >= 0)
    binding = bound.most_common(1)[0][0] if bound else -1
    robot = story.robot[start]
    distance = float(np.hypot(*(story.objects[start, binding, :2] - robot))) if binding >= 0 else math.nan
    short = np.array([story.margin - _best_onward(info, u) for info, u in zip(infos, story.nominal[start : start + length])])
    best = np.array([float(np.max(info["candidate_b"])) if len(info.get("candidate_b", ())) else math.nan for info in infos])
    return Spell(
        start=start, length=length, where=(float(robot[0]), float(robot[1])), binding=binding, binding_distance=distance,
        shortfall=float(np.median(short)), closest=float(np.min(short)), best_b=float(np.nanmedian(best)) if np.any(np.isfinite(best)) else math.nan,
    )


def _verdict(info: dict[str, Any]) -> str:
    if info.get("untrusted"):
        return "untrusted"
    if info.get("nominal_kept"):
        return "kept"
    return "fallback" if info.get("fallback") else "replaced"


def _object_b(info: dict[str, Any], obj: int) -> float | None:
    evaluated = info.get("evaluated")
    if evaluated is None:
        return None
    where = np.flatnonzero(evaluated == obj)
    return float(info["object_b"][where[0]]) if len(where) else None


def _tip(story: Story, obj: int, state: int, before: int) -> TipReport:
    rows = []
    for t in range(max(0, state - before), min(state, story.steps)):
        info = story.infos[t]
        rows.append({
            "step": t,
            "filter": _verdict(info),
            "b_nominal": float(info.get("b_nominal", math.nan)),
            "b_chosen": float(info.get("b_global", math.nan)),
            "binding": int(info.get("binding_object", -1)),
            "object_b": _object_b(info, obj),
            "distance": float(np.hypot(*(story.objects[t, obj, :2] - story.robot[t]))),
        })
    return TipReport(obj=obj, state=state, before=rows)


def summarise(story: Story, config: ExplainConfig | None = None) -> Summary:
    """Frozen spells, runs of fallbacks and tips of `story`."""
    config = config or ExplainConfig()
    frozen = runs(story.frozen)
    spells = [_spell(story, a, n) for a, n in frozen if n >= config.min_frozen_steps]
    fallbacks = [_spell(story, a, n) for a, n in runs(np.array([bool(i.get("fallback")) for i in story.infos], dtype=bool))]
    tips = [_tip(story, obj, state, config.steps_before_tip) for obj, state in story.tips()]
    short = sum(n for _, n in frozen if n < config.min_frozen_steps)
    return Summary(story=story, spells=spells, short_frozen=short, fallbacks=fallbacks, tips=tips, config=config)


# -- printing ------------------------------------------------------------------------------


def _steps(story: Story, start: int, length: int) -> str:
    seconds = length * story.period
    span = f"step {start}" if length == 1 else f"steps {start}-{start + length - 1}"
    return f"{span} ({start * story.period:.2f} s, {length} step{'s' if length != 1 else ''} = {seconds:.2f} s)"


def _where(story: Story, spell: Spell) -> str:
    x, y = spell.where
    text = f"at ({x:+.3f}, {y:+.3f})"
    if story.goal is not None:
        text += f", {float(np.hypot(x - story.goal[0], y - story.goal[1])):.2f} m from the goal"
    return text


def _bound(spell: Spell) -> str:
    if spell.binding < 0:
        return "no object evaluated"
    return f"bound by object {spell.binding} ({spell.binding_distance:.3f} m from the robot)"


def _number(value: float | None, digits: int = 3) -> str:
    if value is None:
        return "not evaluated"
    return "inf" if value == math.inf else "-inf" if value == -math.inf else f"{value:+.{digits}f}"


def _counts(story: Story) -> str:
    verdicts = Counter(_verdict(info) for info in story.infos)
    evaluated = [len(info.get("evaluated", ())) for info in story.infos if "evaluated" in info]
    why = Counter(reason for info in story.infos for reasons in info.get("evaluated_why", ()) for reason in reasons.split("+"))
    per_step = {name: why[name] / max(len(evaluated), 1) for name in ("near", "moved", "tilted", "other") if why[name]}
    reasons = ", ".join(f"{name} {v:.1f}" for name, v in per_step.items())
    line = (
        f"the nominal kept on {verdicts['kept']} steps, replaced on {verdicts['replaced'] + verdicts['fallback']} "
        f"({verdicts['fallback']} of them fallbacks)" + (f", untrusted on {verdicts['untrusted']}" if verdicts["untrusted"] else "")
    )
    line += f"; {np.mean(evaluated) if evaluated else 0:.1f} objects evaluated per step" + (f" (why: {reasons})" if reasons else "")
    return line + _out_of_reach(story)


def _out_of_reach(story: Story) -> str:
    """The objects beyond the robot's reach, not asked about (`runtime.reach`): per step, and the
    moving ones among them by index (what the reach rule set aside)."""
    explained = [info for info in story.infos if "out_of_reach" in info]
    if not explained:
        return ""
    beyond = np.mean([len(info["out_of_reach"]) for info in explained])
    moving = Counter(int(i) for info in explained for i in info["out_of_reach_moving"])
    text = f"; {beyond:.1f} out of reach per step, not asked about"
    if moving:
        named = ", ".join(f"{i} ({n} step{'s' if n != 1 else ''})" for i, n in sorted(moving.items())[:10])
        text += f", moving beyond reach: object {named}" + (" ..." if len(moving) > 10 else "")
    return text


def format_summary(summary: Summary) -> str:
    """The summary as lines of text: the episode, then frozen spells, fallbacks and tips."""
    story, config = summary.story, summary.config
    how = "closed loop: the filter's moves drove the robot" if story.closed_loop else "replayed: the filter was asked at each recorded state"
    lines = [f"{story.title}: {story.steps} steps ({story.steps * story.period:.2f} s), {how}; margin {story.margin:g}"]
    if story.result is not None:
        r = story.result
        lines.append(f"  outcome: {'reached' if r.reached else 'not reached'}, {'safe' if r.safe else 'UNSAFE'}, {r.final_distance:.3f} m from the goal")
    lines.append("  " + _counts(story))
    lines.append(f"frozen spells (the filter's move under a tenth of the nominal's, {config.min_frozen_steps} steps or more): {len(summary.spells)}")
    for k, spell in enumerate(summary.spells[: config.most_listed], start=1):
        lines.append(
            f"  {k}. {_steps(story, spell.start, spell.length)} {_where(story, spell)}; {_bound(spell)}; "
            f"the best move onward {_below(spell.shortfall)} the margin {story.margin:g} (median; closest {_below(spell.closest)})"
        )
    _more(lines, summary.spells, config)
    if summary.short_frozen:
        lines.append(f"  (and {summary.short_frozen} frozen steps in shorter runs)")
    steps = sum(f.length for f in summary.fallbacks)
    lines.append(f"fallbacks (no candidate met the margin; the safest was taken): {steps} steps in {len(summary.fallbacks)} runs")
    for spell in summary.fallbacks[: config.most_listed]:
        lines.append(f"  {_steps(story, spell.start, spell.length)} {_where(story, spell)}; {_bound(spell)}; best candidate B {_number(spell.best_b)} (median)")
    _more(lines, summary.fallbacks, config)
    lines.append(f"tips (tilt reached {SAFETY_THRESHOLD_DEG:g}°): {len(summary.tips)}")
    for tip in summary.tips:
        lines.append(f"  object {tip.obj} at state {tip.state} ({tip.state * story.period:.2f} s); the {len(tip.before)} decisions before it:")
        lines.append(f"    | step | filter | B nominal | B chosen | binding | B of object {tip.obj} | distance (m) |")
        for row in tip.before:
            lines.append(
                f"    | {row['step']} | {row['filter']} | {_number(row['b_nominal'])} | {_number(row['b_chosen'])} | "
                f"{row['binding']} | {_number(row['object_b'])} | {row['distance']:.3f} |"
            )
    return "\n".join(lines)


def _below(shortfall: float) -> str:
    if shortfall == math.inf:
        return "(none moves) below"
    return f"{shortfall:.3f} below" if shortfall >= 0 else f"{-shortfall:.3f} above"


def _more(lines: list[str], listed: list, config: ExplainConfig) -> None:
    if len(listed) > config.most_listed:
        lines.append(f"  ... and {len(listed) - config.most_listed} more")
