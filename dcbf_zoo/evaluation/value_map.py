"""`dcbf value-map`: B_global over end-effector positions for one scene (the paper's Fig. 2)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.barriers.inference import encode_window, reads_reference, score_actions, torch_threads
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.scene import SceneSpec, scene_geometry
from dcbf_zoo.sim.tasks import Task, make_episode
from dcbf_zoo.sim.world import ClutterWorld
from dcbf_zoo.zoo.load import load_barrier

GRID = 121


def value_map(
    barrier, window: np.ndarray, extent: tuple[float, float], grid: int = GRID, geometry: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """B_global at every point of a grid×grid lattice over the table, for objects' history `window`
    (T, N, 4) (and their geometry (N, 3), `scene_geometry`, for a barrier that reads it): xs (grid,),
    ys (grid,), values (grid, grid) indexed [y, x]."""
    xs = np.linspace(-extent[0] / 2, extent[0] / 2, grid)
    ys = np.linspace(-extent[1] / 2, extent[1] / 2, grid)
    points = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    if reads_reference(barrier):
        return xs, ys, _standing_values(barrier, window, points, geometry).reshape(grid, grid)
    encoding, origin = encode_window(barrier, window, geometry=geometry)
    values = np.full(len(points), np.inf)
    for start in range(0, len(points), 2048):  # bounded memory: N x 2048 scores at a time
        chunk = points[start : start + 2048]
        values[start : start + len(chunk)] = score_actions(barrier, encoding, origin, np.zeros(2), chunk).min(axis=0)
    return xs, ys, values.reshape(grid, grid)


def _standing_values(barrier, window: np.ndarray, points: np.ndarray, geometry: np.ndarray | None, chunk: int = 128) -> np.ndarray:
    """(P,) B_global of the robot standing at each of (P, 2) points, for a barrier whose frame
    turns to where the robot is (`barriers.frames`): every object is encoded once per point."""
    import torch

    n = window.shape[1]
    values = np.full(len(points), np.inf)
    if n == 0:
        return values
    for start in range(0, len(points), chunk):
        part = points[start : start + chunk]
        reps = len(part)
        tiled = np.repeat(window, reps, axis=1)  # (T, N * P): object k's copies at k * P .. k * P + P - 1
        robots = np.tile(part, (n, 1))
        geo = None if geometry is None else np.repeat(geometry, reps, axis=0)
        encoding, origin = encode_window(barrier, tiled, geometry=geo, robot=robots)
        with torch_threads(1), torch.inference_mode():
            b = barrier.score(encoding, torch.from_numpy((robots - origin).astype(np.float32))).numpy()
        values[start : start + reps] = b.reshape(n, reps).min(axis=0)
    return values


@dataclass(frozen=True)
class PushedScene:
    """Episode `seed`'s scene after some Do Nothing steps: what a value map is drawn over, its
    scene built once."""

    spec: SceneSpec
    task: Task
    states: np.ndarray
    """(push_steps + 1, N, 4) the objects' states from the start."""
    robot: np.ndarray
    """(2,) where the end effector stands after the push."""
    shapes: np.ndarray
    """(N, 3) the objects' geometry (`scene_geometry`), for a barrier that reads it."""

    def window(self, history: int) -> np.ndarray:
        """(history, N, 4) the last `history` states, the first repeated where there are fewer."""
        window = self.states[-history:]
        if len(window) < history:
            window = np.concatenate([np.repeat(window[:1], history - len(window), axis=0), window])
        return window

    def geometry(self, barrier) -> np.ndarray | None:
        """The objects' geometry when the barrier reads it, else None."""
        return self.shapes if getattr(barrier.config, "uses_geometry", False) else None


def pushed_scene(config: SceneConfig, seed: int, push_steps: int) -> PushedScene:
    """Episode `seed` after `push_steps` Do Nothing steps."""
    spec, task = make_episode(config, seed)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    states = [world.object_states()]
    nominal = DoNothing(config.max_step)
    for _ in range(push_steps):
        world.step(nominal.act({"robot": world.robot_xy, "goal": task.goal, "objects": states[-1]}))
        states.append(world.object_states())
    return PushedScene(spec, task, np.array(states), world.robot_xy, scene_geometry(spec, config))


def free_ruled_out(barrier, scenes: list[PushedScene], config: SceneConfig, grid: int = GRID) -> float:
    """Mean over pushed scenes (`pushed_scene`: after some Do Nothing steps, so that bottles are in
    contact) of the share of free end-effector positions in the object area (clear of every
    object, so safe by ground truth) that B_global rules out: how conservative the barrier is."""
    shares = []
    for scene in scenes:
        window = scene.window(barrier.config.history)
        xs, ys, values = value_map(barrier, window, config.area, grid=grid, geometry=scene.geometry(barrier))
        points = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
        clearance = np.min(np.linalg.norm(points[:, None] - window[-1, None, :, :2], axis=2), axis=1)
        free = clearance > config.largest_radius + config.ee_radius
        shares.append(float(np.mean(values.reshape(-1)[free] < 0)))
    return float(np.mean(shares))


RUNS_DIR = Path("runs") / "value-map"
"""Where `dcbf value-map` draws unless told (not the working directory, where it would pile up)."""


def default_out(barriers: list[str], n_objects: int, seed: int, push_steps: int, runs_dir: Path = RUNS_DIR) -> Path:
    """runs/value-map/<barriers>_<N>-bottles_seed<S>_push<P>.png: the same settings draw the same picture."""
    names = "+".join(Path(b).name for b in barriers)
    return runs_dir / f"{names}_{n_objects}-bottles_seed{seed}_push{push_steps}.png"


def plot_value_maps(barriers: list[str], n_objects: int, seed: int, out: Path, push_steps: int = 0) -> Path:
    """One panel per barrier, the same scene: B_global, its zero contour, the bottles, start and goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    config = scene_for(n_objects)
    loaded = [load_barrier(b) for b in barriers]
    scene = pushed_scene(config, seed, push_steps)
    window, task, robot = scene.window(loaded[0].config.history), scene.task, scene.robot
    fig, axes = plt.subplots(1, len(loaded), figsize=(5.2 * len(loaded), 4.6), squeeze=False)
    for ax, name, barrier in zip(axes[0], barriers, loaded):
        geometry = scene.geometry(barrier)
        xs, ys, values = value_map(barrier, window[-barrier.config.history :], config.table_size, geometry=geometry)
        limit = float(np.nanmax(np.abs(values[np.isfinite(values)]))) or 1.0
        image = ax.pcolormesh(xs, ys, values, cmap="RdBu", vmin=-limit, vmax=limit, shading="auto")
        ax.contour(xs, ys, values, levels=[0.0], colors="k", linewidths=1.2)
        for x, y, _, tilt in window[-1]:
            ax.add_patch(Circle((x, y), config.bottle_radius, fill=False, edgecolor="k", linewidth=0.5))
        ax.plot(*task.start, "o", color="#2ca02c", label="start")
        ax.plot(*task.goal, "*", color="#ff7f0e", markersize=11, label="goal")
        ax.plot(*robot, "x", color="k", label="end effector")
        ax.set_aspect("equal")
        ax.set_xlabel("end-effector x (m)")
        ax.set_ylabel("end-effector y (m)")
        unsafe = float(np.mean(values < 0))
        ax.set_title(f"{Path(name).name}: B_global (black: B = 0)\n{unsafe:.0%} of the table ruled out", fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.8, label="B_global")
    axes[0, 0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"{n_objects} bottles, seed {seed}, after {push_steps} Do Nothing steps")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
