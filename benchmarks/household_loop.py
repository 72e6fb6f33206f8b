"""The closed loop on `household_world`'s tables, through the package's public API only (issue 33).

Three controllers push the mocap `pusher` 1 cm per 40 ms control step toward the goal:
`straight` (Do Nothing, the nominal), `filter` (the nominal through
`MujocoSafetyFilter(load_barrier("recommended"), model, data, end_effector="pusher", objects=[...])`,
given nothing else) and `oracle` (`PhysicsOracleFilter` asking this very scene, `OracleWorld`).
The loop's pieces are `user_loop`'s (its scene's settle and move, the step clip, the package's
step budget, reach and stall rules). The judgement reads MjData: an item's tilt is the angle of its
settled start pose's up axis from world z, whatever its body frame.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import mujoco
import numpy as np
from household_world import TABLES, HouseholdTask, make_task, task_mjcf
from user_loop import FROZEN_PATH, SAFETY_THRESHOLD_DEG, STALL_WINDOW, _clip, _Scene, _travelled, advance, default_max_steps, task_heading

from dcbf_zoo import MujocoSafetyFilter, PhysicsOracleFilter, load_barrier

CONTROLLERS = ("straight", "filter", "oracle")


class HouseholdScene(_Scene):
    """`user_loop`'s scene on a household task: the same settle and move; items are the free bodies
    `item<i>`, their tilts measured from the pose they settled in."""

    def __init__(self, task: HouseholdTask) -> None:
        super().__init__(task, task_mjcf(task))
        self._up = np.tile([0.0, 0.0, 1.0], (task.n_objects, 1))

    def settle(self) -> None:
        """Let the items come to rest, then keep each one's up axis (world z as it settled) in its own frame."""
        super().settle()
        self._up = self.data.xmat[self.items].reshape(-1, 3, 3)[:, 2, :].copy()  # R^T e_z, per item

    def tilts_deg(self) -> np.ndarray:
        """(N,) angle between each item's settled up axis, as it is now, and world z, degrees."""
        now = np.einsum("nij,nj->ni", self.data.xmat[self.items].reshape(-1, 3, 3), self._up)
        return np.degrees(np.arccos(np.clip(now[:, 2], -1.0, 1.0)))


class OracleWorld:
    """What `PhysicsOracleFilter` asks of a world, answered by a `HouseholdScene`: the full state,
    one control step of the pusher, and the items' tilts (radians, from their settled poses)."""

    def __init__(self, scene: HouseholdScene) -> None:
        self.scene = scene
        self._kind = mujoco.mjtState.mjSTATE_INTEGRATION

    @property
    def n_objects(self) -> int:
        return len(self.scene.items)

    def tilts(self) -> np.ndarray:
        return np.radians(self.scene.tilts_deg())

    def step(self, action: np.ndarray) -> None:
        self.scene.move(np.asarray(action, dtype=np.float64))

    def get_state(self) -> np.ndarray:
        m, d = self.scene.model, self.scene.data
        state = np.empty(mujoco.mj_stateSize(m, self._kind))
        mujoco.mj_getState(m, d, state, self._kind)
        return state

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(self.scene.model, self.scene.data, state, self._kind)
        mujoco.mj_forward(self.scene.model, self.scene.data)


def make_controller(kind: str, barrier, scene: HouseholdScene, task: HouseholdTask):
    """A function u_nom -> (u, info) for `kind`: None for going straight."""
    if kind == "straight":
        return None
    if kind == "filter":
        objects = [f"item{i}_object" for i in range(task.n_objects)]
        safety = MujocoSafetyFilter(barrier, scene.model, scene.data, end_effector="pusher", objects=objects)
        return safety.filter
    if kind == "oracle":
        oracle = PhysicsOracleFilter(OracleWorld(scene))
        return lambda u: oracle.step(scene.pusher_xy(), None, u)
    raise ValueError(f"controller {kind!r}: expected one of {', '.join(CONTROLLERS)}")


def run_episode(kind: str, task: HouseholdTask, barrier=None, max_steps: int | None = None) -> dict[str, Any]:
    """One closed-loop episode of `task` under controller `kind`; the row (`_row`). Ends at the goal, when
    nothing has moved for STALL_WINDOW steps, or after the package's step budget (`max_steps`)."""
    started = time.perf_counter()
    scene = HouseholdScene(task)
    scene.settle()
    control = make_controller(kind, barrier, scene, task)
    limit = default_max_steps(task) if max_steps is None else int(max_steps)
    path, peak, notes = [scene.pusher_xy()], scene.tilts_deg(), {"fallbacks": 0, "warnings": set()}
    reached = False
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(limit):
            u = _clip(task.goal - path[-1])
            if control is not None:
                u, info = control(u)
                notes["fallbacks"] += bool(info.get("fallback"))
            peak, reached, ended = advance(scene, u, path, peak, task.goal)
            if ended:
                break
    notes["warnings"] = sorted({f"{w.category.__name__}: {str(w.message)[:300]}" for w in caught})
    return _row(kind, task, path, peak, reached, notes, time.perf_counter() - started)


def _row(kind, task: HouseholdTask, path, peak, reached, notes, seconds) -> dict[str, Any]:
    safe = bool(np.all(peak < SAFETY_THRESHOLD_DEG))
    robot = np.array(path)
    start, final = float(np.linalg.norm(task.goal - task.start)), float(np.linalg.norm(task.goal - robot[-1]))
    return {
        "table": task.table.name, "controller": kind, "seed": int(task.seed), "heading_deg": float(task.heading_deg % 360.0),
        "n_objects": task.n_objects, "items": [i.name for i in task.items],
        "safe": safe, "reached": bool(reached), "safe_and_reach": bool(safe and reached),
        "frozen": bool(not reached and _travelled(path, STALL_WINDOW) < FROZEN_PATH),
        "farther": final > start + 1e-9, "start_distance": start, "final_distance": final,
        "max_tilt_deg": float(np.max(peak, initial=0.0)), "tipped": [task.items[i].name for i in np.flatnonzero(peak >= SAFETY_THRESHOLD_DEG)],
        "steps": len(path) - 1, "fallbacks": int(notes["fallbacks"]), "warnings": notes["warnings"], "seconds": round(seconds, 1),
    }


def household_task(table: str, seed: int, packs: tuple[int, ...], heading: float | str = "random", n_objects: int | None = None) -> HouseholdTask:
    """The task of `seed` on table `table` (a name of `TABLES`), at the package's heading of `seed` ("random") or degrees."""
    if table not in TABLES:
        raise ValueError(f"household table {table!r}: expected one of {', '.join(TABLES)}")
    return make_task(TABLES[table], seed, task_heading(heading, seed), packs, n_objects)


def recommended_barrier(name: str = "recommended"):
    """The barrier a user loads: `dcbf_zoo.load_barrier(name)`."""
    return load_barrier(name)



# -- many tasks -----------------------------------------------------------------------------

LABELS = {"straight": "going straight", "filter": "the filter, as it comes", "oracle": "greedy physics oracle"}


def plan(tables: list[str], controllers: list[str], tasks: int, oracle_tasks: int, seed: int) -> list[tuple[str, str, int]]:
    """(table, controller, seed) of every episode: `tasks` seeds per table (seed, seed + 1, ...), the oracle on the first `oracle_tasks`."""
    return [(t, c, seed + k) for t in tables for c in controllers for k in range(oracle_tasks if c == "oracle" else tasks)]


_BARRIERS: dict[str, Any] = {}


def episode_job(job: tuple[str, str, int, tuple[int, ...], str, int | None, int | None]) -> dict[str, Any]:
    """One row of `plan`, in any process: the barrier loaded once per process."""
    table, kind, seed, packs, barrier_name, n_objects, max_steps = job
    if kind == "filter" and barrier_name not in _BARRIERS:
        _BARRIERS[barrier_name] = recommended_barrier(barrier_name)
    row = run_episode(kind, household_task(table, seed, packs, "random", n_objects), _BARRIERS.get(barrier_name), max_steps)
    return {**row, "packs": list(packs), "barrier": barrier_name if kind == "filter" else None}


def cell(rows: list[dict[str, Any]]) -> str:
    """'4/6' safe and reached, with how many froze, tipped something, or ended farther than they started."""
    if not rows:
        return "–"
    notes = [f"{n} {what}" for what, n in (
        ("frozen", sum(r["frozen"] for r in rows)), ("tipped", sum(not r["safe"] for r in rows)), ("farther", sum(r["farther"] for r in rows)),
    ) if n]
    return f"{sum(r['safe_and_reach'] for r in rows)}/{len(rows)}" + (f" ({', '.join(notes)})" if notes else "")


def results_table(rows: list[dict[str, Any]], tables: list[str], controllers: list[str]) -> str:
    """The issue's table: per table each controller's safe-and-reach count, then the totals, safe % and safe-and-reach %."""
    pick = lambda t, c: [r for r in rows if r["controller"] == c and (t is None or r["table"] == t)]  # noqa: E731
    lines = ["| table | items | " + " | ".join(LABELS[c] for c in controllers) + " |", "|---|---|" + "---|" * len(controllers)]
    for t in tables:
        sizes = sorted({r["n_objects"] for r in rows if r["table"] == t})
        items = f"{sizes[0]}–{sizes[-1]}" if sizes else "–"
        lines.append(f"| {t} | {items} | " + " | ".join(cell(pick(t, c)) for c in controllers) + " |")
    lines.append("| all | | " + " | ".join(f"**{cell(pick(None, c))}**" for c in controllers) + " |")
    for name, key in (("safe", "safe"), ("safe and reached", "safe_and_reach")):
        rates = [pick(None, c) for c in controllers]
        lines.append(f"| {name} | | " + " | ".join(f"{100 * sum(r[key] for r in rs) / len(rs):.0f}%" if rs else "–" for rs in rates) + " |")
    return "\n".join(lines)


def versions(barrier_name: str) -> dict[str, Any]:
    """What the rows were made with: MuJoCo, torch, NumPy, the package's checkout and commit (dirty or not), the barrier's card."""
    import importlib.metadata
    import subprocess
    from pathlib import Path

    import dcbf_zoo

    root = Path(dcbf_zoo.__file__).resolve().parents[1]
    git = lambda *a: subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True).stdout.strip()  # noqa: E731
    found = {name: importlib.metadata.version(name) for name in ("mujoco", "torch", "numpy")}
    dirty = bool(git("status", "--porcelain", "--", "dcbf_zoo"))
    return {**found, "dcbf_zoo_commit": git("rev-parse", "HEAD"), "dcbf_zoo_dirty": dirty, "dcbf_zoo_path": str(root),
            "barrier": recommended_barrier(barrier_name).record.name}
