"""`--rerun FILE.rrd`: an explained episode as a Rerun recording, to scrub in the Rerun viewer.

Needs the optional rerun-sdk (`pip install "dcbf_zoo[viewer]"`); open the file with `rerun FILE.rrd`.
Two timelines, `step` (the control step) and `time` (seconds); z is up, metres throughout:

    world/table              the table top (static)
    world/objects            every object as a cylinder, coloured by tilt (blue upright, amber
                             from 3 deg, red from 15 deg) and leaning by its tilt the way its
                             centre moved since the start (the states give the tilt, not its direction)
    world/robot              the end effector; world/robot/path its whole path (static)
    world/fan                the candidates the filter scored, from the robot at the height of the
                             bottles' tops, coloured by B (red below the margin, green above),
                             drawn FAN_SCALE times their length
    world/binding            the object that bound the choice, outlined
    b/nominal, b/chosen, b/margin   B_global of the nominal and of the chosen move, and the margin
    tilt/<i>                 tilt (deg) of each object that tilted by more than 1 deg
    events                   a line at each frozen spell, fallback run and tip of the summary

`write_recording` returns the file's size; a recording is a few hundred kB per second of a
40-object episode (README: Explaining a decision).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dcbf_zoo.evaluation.explain import Summary
from dcbf_zoo.evaluation.explain_plot import b_colours
from dcbf_zoo.sim.render import tilt_colours

APPLICATION = "dcbf_zoo_explain"
FAN_SCALE = 20.0
"""The fan's arrows are this many times the moves' length (a centimetre would vanish among bottles)."""
TOUCHED_DEG = 1.0
INSTALL = 'the Rerun recording needs rerun-sdk: pip install "dcbf_zoo[viewer]" (or pip install rerun-sdk)'


def rerun_sdk():
    """The rerun module, or an ImportError that says how to install it."""
    try:
        import rerun
    except ImportError:
        raise ImportError(INSTALL) from None
    return rerun


def lean_quaternions(objects: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """(S, N, 4) xyzw rotations that tilt each object's axis by its tilt, toward where its centre
    moved since the first state (away from the robot while it has not moved). objects (S, N, 4),
    robot (S, 2)."""
    moved = objects[:, :, :2] - objects[:1, :, :2]
    away = objects[:, :, :2] - robot[:, None, :]
    direction = np.where(np.linalg.norm(moved, axis=-1, keepdims=True) > 1e-3, moved, away)
    direction /= np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
    # turning z about the horizontal axis z x d by the tilt moves the top along d
    axis = np.stack([-direction[..., 1], direction[..., 0], np.zeros(direction.shape[:-1])], axis=-1)
    half = objects[:, :, 3] / 2
    return np.concatenate([axis * np.sin(half)[..., None], np.cos(half)[..., None]], axis=-1)


def write_recording(summary: Summary, out: str | Path) -> int:
    """Write the summarised story to the .rrd file `out`; returns its size in bytes."""
    rr = rerun_sdk()
    story = summary.story
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION, recording_id=f"{story.title}")
    rec.save(out)
    rec.set_log_time_enabled(False)  # the episode's own timelines only: when it was written says nothing of it
    rec.send_recording_name(story.title)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _statics(rr, rec, story)
    _states(rr, rec, story)
    _curves(rr, rec, summary)
    _events(rr, rec, summary)
    rec.flush()
    rec.disconnect()
    return out.stat().st_size


def _statics(rr, rec, story) -> None:
    config, spec = story.scene.get("config"), story.scene.get("spec")
    if config is not None:
        sx, sy = config.table_size
        yaw = float(getattr(spec, "heading", 0.0))  # a turned task's table turns with it
        turn = [[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]]
        table = rr.Boxes3D(centers=[[0, 0, -0.005]], half_sizes=[[sx / 2, sy / 2, 0.005]], quaternions=turn, colors=[[140, 107, 76]])
        rec.log("world/table", table, static=True)
    path = np.column_stack([story.robot, np.full(len(story.robot), story.push_height or 0.0)])
    rec.log("world/robot/path", rr.LineStrips3D([path], colors=[[20, 20, 20]], radii=0.002), static=True)


def _sizes(story) -> tuple[np.ndarray, np.ndarray]:
    n = story.objects.shape[1]
    if story.sizes is not None:
        return story.sizes[:, 0].astype(np.float32), story.sizes[:, 1].astype(np.float32)
    return np.full(n, 0.05, np.float32), np.full(n, 0.2, np.float32)


def _states(rr, rec, story) -> None:
    """The objects, the robot, the fan and the binding object at each state."""
    radius, height = _sizes(story)
    top = float(np.max(height, initial=0.2)) + 0.04
    quats = lean_quaternions(story.objects, story.robot)
    colours = (tilt_colours(np.degrees(story.objects[:, :, 3]).ravel()).reshape(*story.objects.shape[:2], 4) * 255).astype(np.uint8)
    push = story.push_height or 0.0
    for t in range(len(story.objects)):
        rec.set_time("step", sequence=t)
        rec.set_time("time", duration=t * story.period)
        rec.log("world/objects", rr.Cylinders3D(lengths=height, radii=radius, centers=story.objects[t, :, :3], quaternions=quats[t], colors=colours[t]))
        rec.log("world/robot", rr.Points3D([[*story.robot[t], push]], radii=0.012, colors=[[20, 20, 20]]))
        info = story.infos[t] if t < story.steps else {}
        if "candidates" in info:
            c = info["candidates"] * FAN_SCALE
            vectors = np.column_stack([c, np.zeros(len(c))])
            origins = np.tile([*story.robot[t], top], (len(c), 1))
            rec.log("world/fan", rr.Arrows3D(origins=origins, vectors=vectors, colors=b_colours(info["candidate_b"], story.margin), radii=0.002))
        else:
            rec.log("world/fan", rr.Clear(recursive=False))
        binding = int(info.get("binding_object", -1))
        if binding >= 0:
            rec.log("world/binding", rr.Cylinders3D(
                lengths=[height[binding] + 0.02], radii=[radius[binding] + 0.012], centers=[story.objects[t, binding, :3]],
                colors=[[255, 212, 0]], fill_mode=rr.components.FillMode.MajorWireframe,
            ))
        else:
            rec.log("world/binding", rr.Clear(recursive=False))


def _finite(values: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(values), values, np.nan)


def _curves(rr, rec, summary: Summary) -> None:
    """The B curves and the touched objects' tilts, each sent as one column."""
    story = summary.story
    steps = np.arange(story.steps)
    indexes = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("time", duration=steps * story.period)]
    for name, values in (
        ("b/nominal", story.column("b_nominal")),
        ("b/chosen", story.column("b_global")),
        ("b/margin", np.full(story.steps, story.margin)),
    ):
        rec.send_columns(name, indexes=indexes, columns=rr.Scalars.columns(scalars=_finite(values)))
    states = np.arange(len(story.objects))
    tilt = np.degrees(story.objects[:, :, 3])
    state_indexes = [rr.TimeColumn("step", sequence=states), rr.TimeColumn("time", duration=states * story.period)]
    for i in np.flatnonzero(tilt.max(axis=0, initial=0.0) > TOUCHED_DEG):
        rec.send_columns(f"tilt/{i}", indexes=state_indexes, columns=rr.Scalars.columns(scalars=tilt[:, i]))


def _events(rr, rec, summary: Summary) -> None:
    story = summary.story
    events = [(s.start, f"frozen for {s.length} steps, bound by object {s.binding}", "WARN") for s in summary.spells]
    events += [(f.start, f"fallback for {f.length} steps, bound by object {f.binding}", "WARN") for f in summary.fallbacks]
    events += [(tip.state, f"object {tip.obj} tipped past 15 deg", "ERROR") for tip in summary.tips]
    for step, text, level in sorted(events):
        rec.set_time("step", sequence=step)
        rec.set_time("time", duration=step * story.period)
        rec.log("events", rr.TextLog(text, level=level))

