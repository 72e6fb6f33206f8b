"""Pictures of episodes: a top-down view of the table and the tilt traces of touched bottles."""

from __future__ import annotations

import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.rollout import EpisodeRecord

TOUCH_TILT_DEG = 1.0
TOUCH_MOTION = 0.005


def touched_objects(record: EpisodeRecord) -> np.ndarray:
    """Indices of bottles that tilted by more than 1 deg or moved by more than 5 mm."""
    tilt = np.degrees(record.objects[:, :, 3]).max(axis=0)
    moved = np.linalg.norm(record.objects[:, :, :2] - record.objects[0, :, :2], axis=2).max(axis=0)
    return np.flatnonzero((tilt > TOUCH_TILT_DEG) | (moved > TOUCH_MOTION))


def draw_top_down(ax, record: EpisodeRecord, config: SceneConfig, title: str) -> None:
    """Table, bottles at start (outlines) and end (filled; red when tipped past 15 deg), path, start, goal."""
    from matplotlib.patches import Circle, Rectangle

    tx, ty = config.table_size
    ax.add_patch(Rectangle((-tx / 2, -ty / 2), tx, ty, facecolor="#efe6d8", edgecolor="#9c8f7a"))
    tipped = np.degrees(record.objects[:, :, 3]).max(axis=0) >= SAFETY_THRESHOLD_DEG
    for i in range(record.spec.n_objects):
        r = record.spec.radius[i]
        ax.add_patch(Circle(record.objects[0, i, :2], r, fill=False, edgecolor="#7d8fa8", linewidth=0.6, linestyle=":"))
        colour = "#d62728" if tipped[i] else "#4a78c2"
        ax.add_patch(Circle(record.objects[-1, i, :2], r, facecolor=colour, edgecolor="k", linewidth=0.4, alpha=0.85))
    ax.plot(record.robot[:, 0], record.robot[:, 1], color="k", linewidth=1.2, label="end-effector path")
    ax.plot(*record.task.start, marker="o", color="#2ca02c", markersize=7, linestyle="", label="start")
    ax.plot(*record.task.goal, marker="*", color="#ff7f0e", markersize=12, linestyle="", label="goal")
    ax.set_xlim(-tx / 2, tx / 2)
    ax.set_ylim(-ty / 2, ty / 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=9)


def draw_tilt_traces(ax, record: EpisodeRecord, config: SceneConfig, title: str) -> None:
    """Tilt over time of every touched bottle, with the 15 deg threshold dashed."""
    t = np.arange(len(record.objects)) * config.control_period
    for i in touched_objects(record):
        tilt = np.degrees(record.objects[:, i, 3])
        colour = "#d62728" if tilt.max() >= SAFETY_THRESHOLD_DEG else "#2ca02c"
        ax.plot(t, tilt, color=colour, linewidth=1.0, alpha=0.8)
    ax.axhline(SAFETY_THRESHOLD_DEG, color="k", linestyle="--", linewidth=1.0, label="15° threshold")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tilt (deg)")
    ax.set_xlim(0, max(t[-1], config.control_period))
    ax.set_ylim(0, 95)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
