"""The closed loop a new user runs on `user_world`'s scenes, through the package's public runtime.

A nominal straight to the goal, 1 cm per 40 ms control step, filtered by `MujocoSafetyFilter(barrier,
model, data, end_effector="pusher", objects="item")`, the pusher moved by setting `data.mocap_pos`.
An episode is judged by the package's own rules: tipped past `SAFETY_THRESHOLD_DEG`, reached within
`REACH_TOLERANCE`, stopped when the pusher went less than `STALL_MOTION` over `STALL_WINDOW` steps
while every object rests (`REST_SPEED`), within the package's `step_budget`.

Perception sits where `MujocoSafetyFilter(..., perception=...)` puts it: the filter reads what it
reports of the objects, the judgement reads MjData. One with `reset(seed=...)` is reseeded from each
task's seed, so a task's noise depends on its seed alone.
"""

from __future__ import annotations

import copy
import inspect
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np
from user_world import FAMILIES, UserFamily, UserTask, heading_degrees, make_task, task_mjcf, user_family
from user_world import HEADINGS as FIXED_HEADINGS

from dcbf_zoo.evaluation.benchmark import wilson
from dcbf_zoo.evaluation.closed_loop import published_barrier
from dcbf_zoo.evaluation.suite import suite_table
from dcbf_zoo.jobs import run_jobs
from dcbf_zoo.rollout.episode import REST_SPEED, STALL_MOTION, STALL_WINDOW
from dcbf_zoo.runtime.envelope import EnvelopeWarning
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter
from dcbf_zoo.sim.heading import FULL_CIRCLE, RANDOM, episode_heading
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, SAFETY_THRESHOLD_DEG, step_budget

HEADINGS = {**FIXED_HEADINGS, RANDOM: RANDOM}
"""The heading settings a run names: the writer's fixed ones (degrees) and "random"."""


def task_heading(heading: float | str, seed: int) -> float:
    """The degrees `user_world.make_task` turns the task of `seed` by: for "random" the package's
    heading of episode `seed` (`dcbf_zoo.sim.heading.episode_heading` over the full circle, its
    own stream, so a user task and a package task of one seed share a heading), else the degrees
    given or named (`user_world.heading_degrees`)."""
    if isinstance(heading, str) and heading.strip().lower() == RANDOM:
        return math.degrees(episode_heading(FULL_CIRCLE, seed))
    return heading_degrees(heading)


SUBSTEPS = 20  # MuJoCo steps per control step: a 40 ms control period
MAX_STEP = 0.01  # longest pusher waypoint move per control step, m (1 cm per 40 ms)
SETTLE_STEPS = 100  # MuJoCo steps the objects rest on the table before the first control step
FROZEN_PATH = 0.01  # frozen: not reached, and the pusher travelled less than this over the last STALL_WINDOW steps, m


class PerceptionModel(Protocol):
    """What the runner needs of a perception model: the observation the filter reads, made from the true one."""

    def observe(self, observation: dict[str, Any]) -> dict[str, Any]: ...


def user_filter(barrier, model, data, perception: PerceptionModel | None = None) -> MujocoSafetyFilter:
    """The filter a user attaches to the scene; with `perception`, the filter reads the objects
    through it while `data` (and the judgement of the episode) stays the world as it is."""
    return MujocoSafetyFilter(barrier, model, data, end_effector="pusher", objects="item", perception=perception)


def _reseed(perception: PerceptionModel | None, seed: int) -> None:
    """Start the perception's episode from the task's seed, where it can be told one."""
    reset = getattr(perception, "reset", None)
    if reset is None:
        return
    if "seed" in inspect.signature(reset).parameters:
        reset(seed=seed)
    else:
        reset()


def default_max_steps(task: UserTask) -> int:
    """The package's `step_budget` of the task's straight path."""
    return step_budget(float(np.linalg.norm(task.goal - task.start)), MAX_STEP)


class _Scene:
    """The compiled task: MjData and named accessors for what the loop reads and moves."""

    def __init__(self, task: UserTask, mjcf: str | None = None) -> None:
        """`mjcf`: the scene's text, if not `user_world`'s (free bodies `item<i>` and a mocap `pusher`)."""
        self.model = mujoco.MjModel.from_xml_string(task_mjcf(task) if mjcf is None else mjcf)
        self.data = mujoco.MjData(self.model)
        self.items = np.array([mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"item{i}") for i in range(task.n_objects)])
        dofs = self.model.jnt_dofadr[self.model.body_jntadr[self.items]]
        self._dofs = (dofs[:, None] + np.arange(6)).ravel()
        self.pusher = self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "pusher")]

    def settle(self) -> None:
        """Let the objects come to rest on the table, then start the clock."""
        mujoco.mj_forward(self.model, self.data)
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0

    def pusher_xy(self) -> np.ndarray:
        """(2,) where the pusher is (a copy)."""
        return self.data.mocap_pos[self.pusher, :2].copy()

    def tilts_deg(self) -> np.ndarray:
        """(N,) true angle between each object's axis and world z, degrees."""
        return np.degrees(np.arccos(np.clip(self.data.xmat[self.items, 8], -1.0, 1.0)))

    def resting(self) -> bool:
        return bool(np.max(np.abs(self.data.qvel[self._dofs]), initial=0.0) < REST_SPEED)

    def move(self, u: np.ndarray) -> None:
        """The pusher's waypoint `u` (2,) ahead, reached at constant speed over the control period."""
        mocap = self.data.mocap_pos[self.pusher]
        start = mocap[:2].copy()
        for k in range(1, SUBSTEPS + 1):
            mocap[:2] = start + (k / SUBSTEPS) * u
            mujoco.mj_step(self.model, self.data)


def _clip(u: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(u))
    return u * (MAX_STEP / norm) if norm > MAX_STEP else u


def advance(scene, u, path: list, peak: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, bool, bool]:
    """One control step of an episode: move the pusher by `u`, append where it is to `path`, and
    return the peak tilts so far, whether it reached `goal`, and whether the episode ends (reached,
    or nothing moved for STALL_WINDOW steps)."""
    scene.move(np.asarray(u, dtype=np.float64))
    path.append(scene.pusher_xy())
    peak = np.maximum(peak, scene.tilts_deg())
    if np.linalg.norm(path[-1] - goal) <= REACH_TOLERANCE:
        return peak, True, True
    return peak, False, _travelled(path, STALL_WINDOW) < STALL_MOTION and scene.resting()


def run_task(barrier, task: UserTask, perception: PerceptionModel | None = None, max_steps: int | None = None) -> dict[str, Any]:
    """One closed-loop episode of `task`: the nominal straight to the goal, through `barrier`'s
    filter (None: unfiltered, Do Nothing), the filter reading through `perception` if given. Ends
    at the goal, when nothing has moved for STALL_WINDOW steps, or after `max_steps`."""
    scene = _Scene(task)
    scene.settle()
    safety = None if barrier is None else user_filter(barrier, scene.model, scene.data, perception)
    _reseed(perception, task.seed)
    limit = default_max_steps(task) if max_steps is None else int(max_steps)
    path = [scene.pusher_xy()]
    peak = scene.tilts_deg()
    fallbacks = kept = untrusted = 0
    envelope: set[str] = set()
    reached = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # kept in the row instead, once per kind
        for _ in range(limit):
            u = _clip(task.goal - path[-1])
            if safety is not None:
                u, info = safety.filter(u)
                fallbacks += bool(info["fallback"])
                kept += bool(info["nominal_kept"])
                untrusted += info["untrusted"] is not None
                envelope.update(info["envelope"])
            peak, reached, ended = advance(scene, u, path, peak, task.goal)
            if ended:
                break
    return _row(task, path, peak, reached, fallbacks, kept, untrusted, envelope, safety is not None)


def _travelled(path: list[np.ndarray], steps: int) -> float:
    """How far the pusher went over its last `steps` steps (inf before it has taken them)."""
    if len(path) <= steps:
        return math.inf
    return float(np.sum(np.linalg.norm(np.diff(np.array(path[-steps - 1 :]), axis=0), axis=1)))


def _row(task: UserTask, path, peak, reached, fallbacks, kept, untrusted, envelope, filtered) -> dict[str, Any]:
    safe = bool(np.all(peak < SAFETY_THRESHOLD_DEG))
    robot = np.array(path)
    return {
        "family": task.family.name,
        "seed": int(task.seed),
        "heading_deg": float(task.heading_deg % 360.0),
        "n_objects": task.n_objects,
        "density": task.n_objects / (task.family.area[0] * task.family.area[1]),
        "safe": safe,
        "reached": bool(reached),
        "safe_and_reach": bool(safe and reached),
        "frozen": bool(not reached and _travelled(path, STALL_WINDOW) < FROZEN_PATH),
        "max_tilt_deg": float(np.max(peak, initial=0.0)),
        "tipped": int(np.sum(peak >= SAFETY_THRESHOLD_DEG)),
        "start_distance": float(np.linalg.norm(task.goal - task.start)),
        "final_distance": float(np.linalg.norm(task.goal - robot[-1])),
        "path_length": float(np.sum(np.linalg.norm(np.diff(robot, axis=0), axis=1))),
        "steps": len(path) - 1,
        "fallbacks": int(fallbacks),
        "nominal_kept": int(kept) if filtered else len(path) - 1,
        "untrusted": int(untrusted),
        "envelope": sorted(envelope),
    }


def run_user_task(
    barrier,
    family: str | UserFamily,
    seed: int,
    heading: float | str = 0.0,
    perception: PerceptionModel | None = None,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """One seeded task of a user scene family at `heading` (degrees, 0 = along +x, or "random"),
    Do Nothing through `barrier` (a loaded barrier; None: unfiltered). The row: safe, reached,
    safe_and_reach, frozen, max_tilt_deg, tipped, start_distance, final_distance (to the goal),
    path_length, steps, fallbacks, nominal_kept, untrusted, envelope (the filter's ways outside the
    barrier's envelope), with the family, seed, heading asked for and heading_deg taken."""
    row = run_task(barrier, make_task(family, seed, task_heading(heading, seed)), perception, max_steps)
    return {**row, "heading": heading}


# -- many tasks -----------------------------------------------------------------------------


@dataclass(frozen=True)
class UserSceneJob:
    """One row of `run_user_scenes`: picklable, so that it travels to a worker."""

    index: int
    barrier: str | None
    family: str | UserFamily
    heading: float | str
    seed: int
    perception: Any = None
    max_steps: int | None = None


NO_BARRIER = ("do-nothing", "do_nothing", "none")
"""Barrier names that mean no filter at all: the nominal straight to the goal."""


def _run_job(job: UserSceneJob) -> tuple[int, dict[str, Any]]:
    barrier = None if job.barrier is None or job.barrier in NO_BARRIER else published_barrier(job.barrier)
    perception = copy.deepcopy(job.perception)  # every task starts from the perception as given, in any order
    row = run_user_task(barrier, job.family, job.seed, job.heading, perception, job.max_steps)
    return job.index, {**row, "barrier": job.barrier or "do-nothing"}


def run_user_scenes(
    barrier_name: str | None,
    families: list[str | UserFamily] | tuple[str | UserFamily, ...],
    headings: list[float | str] | tuple[float | str, ...],
    seeds: list[int] | range,
    perception: PerceptionModel | None = None,
    workers: int = 1,
    max_steps: int | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """A row for every family x heading x seed (in that order), Do Nothing through the published
    barrier `barrier_name` (None or "do-nothing": unfiltered), in `workers` processes. The same
    arguments give the same rows, whatever the workers."""
    for family in families:
        user_family(family)  # refuse an unknown family before any work
    for heading in headings:
        task_heading(heading, 0)
    jobs = [
        UserSceneJob(k, barrier_name, family, heading, int(seed), perception, max_steps)
        for k, (family, heading, seed) in enumerate((f, h, s) for f in families for h in headings for s in seeds)
    ]
    found = dict(run_jobs(_run_job, jobs, workers=workers, progress=progress, desc="user scenes"))
    return [found[k] for k in range(len(jobs))]


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One cell per (family, barrier, heading) of `run_user_scenes` rows, in the suite's schema
    (`evaluation.suite.suite_table`): rates with 95% Wilson intervals; a frozen episode is the
    suite's stall."""
    groups: dict[tuple[str, str, Any], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["family"], row["barrier"], row["heading"]), []).append(row)
    cells = []
    for (family, barrier, heading), group in groups.items():
        n = len(group)
        counts = {key: sum(r[key] for r in group) for key in ("safe_and_reach", "safe", "frozen")}
        cells.append({
            "family": family,
            "method": "do_nothing" if barrier in NO_BARRIER else f"ours:{barrier}",
            "heading": heading,
            "objects": group[0]["n_objects"],
            "density": group[0]["density"],
            "episodes": n,
            **{key: counts[key] / n for key in ("safe_and_reach", "safe")},
            **{f"{key}_ci": wilson(counts[key], n) for key in ("safe_and_reach", "safe")},
            "stall": counts["frozen"] / n,
            "stall_ci": wilson(counts["frozen"], n),
            "final_distance": float(np.mean([r["final_distance"] for r in group])),
        })
    return cells


USER_CELL = "user-mjcf"
"""The folder of a cell of every user family (`user_cell`), as the generalisation suite's committed runs name it."""


def user_cell(methods, heading: float | str, seeds, folder: Path, perception: PerceptionModel | None = None, workers: int = 2, progress: bool = True) -> list[dict[str, Any]]:
    """Every user family, a task per seed, Do Nothing and each published barrier of `methods`
    ("do_nothing", "ours:NAME"; others need the package's world and are left out), at `heading`,
    through `perception`: rows in `folder/rows.jsonl`, the cells (each named `user:<family>`, in the
    suite's schema) in `folder/cells.md` and returned. What the suite's `user-mjcf` cell wrote."""
    rows = []
    for method in (m for m in methods if m == "do_nothing" or m.startswith("ours:")):
        barrier = None if method == "do_nothing" else method.split(":", 1)[1]
        rows += run_user_scenes(barrier, list(FAMILIES), [heading], seeds, perception, workers=workers, progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "rows.jsonl").write_text("".join(json.dumps(r, sort_keys=True, default=float) + "\n" for r in rows))
    cells = [{**cell, "family": f"user:{cell['family']}"} for cell in summarise(rows)]
    (folder / "cells.md").write_text(suite_table(cells) + "\n")
    return cells
