"""`dcbf demo`: every controller on one seeded task, as a table and a picture."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dcbf_zoo.control import make_controller
from dcbf_zoo.control.baselines import CONTROLLERS
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, scene_filter
from dcbf_zoo.evaluation.plots import draw_tilt_traces, draw_top_down
from dcbf_zoo.rollout.episode import EpisodeRecord, EpisodeResult, run_episode
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.zoo.load import load_barrier

LEARNED = "dcbf"
DEMO_CONTROLLERS = (*CONTROLLERS, LEARNED)
DEFAULT_BARRIER = "bottles4-hold10-refined-s0.01"
TITLES = {"do_nothing": "Do Nothing", "backstep": "Back-stepping", "apf": "APF", LEARNED: "DCBF filter"}


def demo_controller(name: str, config: SceneConfig, barrier: str = DEFAULT_BARRIER):
    """A baseline by name, or "dcbf": Do Nothing filtered by the published barrier `barrier`."""
    if name != LEARNED:
        return make_controller(name, config)
    return filtered_nominal(scene_filter(load_barrier(barrier), config), config, name=LEARNED)


@dataclass
class DemoRow:
    name: str
    result: EpisodeResult
    record: EpisodeRecord
    wall_time: float
    robot: str = "sphere"


def run_demo(
    config: SceneConfig, seed: int, controllers: tuple[str, ...] = DEMO_CONTROLLERS, barrier: str = DEFAULT_BARRIER, robot: str = "sphere"
) -> list[DemoRow]:
    """Run each named controller on the task of `seed`, pushing with `robot` (`dcbf_zoo.sim.robots`)."""
    rows = []
    for name in controllers:
        controller = demo_controller(name, config, barrier)
        started = time.perf_counter()
        result, record = run_episode(config, seed, controller, record_states=False, robot=robot)
        rows.append(DemoRow(name, result, record, time.perf_counter() - started, robot))
    return rows


def format_table(rows: list[DemoRow]) -> str:
    """A markdown table: reached, safe, final distance, max tilt, steps, wall time; for an arm also
    the steps in which it (not its tool) touched a bottle and the median tracking error."""
    arm = any(row.robot != "sphere" for row in rows)
    lines = [
        "| controller | reached | safe | final distance (m) | max tilt (deg) | steps | wall time (s) |" + (" arm contacts (steps) | median tracking error (mm) |" if arm else ""),
        "|---|---|---|---|---|---|---|" + ("---|---|" if arm else ""),
    ]
    for row in rows:
        r = row.result
        lines.append(
            f"| {TITLES.get(row.name, row.name)} | {'yes' if r.reached else 'no'} | {'yes' if r.safe else 'no'} | "
            f"{r.final_distance:.3f} | {np.max(r.max_tilt_deg):.1f} | {r.steps} | {row.wall_time:.2f} |"
            + (f" {r.arm_contact_steps} | {1e3 * r.tracking_error_median:.2f} |" if arm else "")
        )
    return "\n".join(lines)


def plot_demo(rows: list[DemoRow], config: SceneConfig, out: Path) -> Path:
    """Top-down views (top row) and tilt traces (bottom row), one column per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(rows), figsize=(4.2 * len(rows), 8.0), squeeze=False)
    for col, row in enumerate(rows):
        r = row.result
        verdict = f"{'reached' if r.reached else 'not reached'}, {'safe' if r.safe else 'UNSAFE'}"
        name = TITLES.get(row.name, row.name)
        draw_top_down(axes[0, col], row.record, config, f"{name}: {verdict}")
        draw_tilt_traces(axes[1, col], row.record, config, f"{name}: tilt of touched bottles")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=8, ncol=3)
    pusher = "" if rows[0].robot == "sphere" else f", pushed by the {rows[0].robot}'s tool tip"
    fig.suptitle(f"{config.n_objects} bottles, seed {rows[0].record.seed}{pusher} (red: tipped past 15°; dotted: bottles at start)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
