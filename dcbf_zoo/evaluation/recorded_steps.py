"""A user's recorded states, step by step, for `dcbf explain --steps FILE`.

What a robot outside the package logged while it ran (or what it would have sent a filter):
at each control step the end effector, the nominal move and every object's state. Two files
hold the same thing; pick the one your logger writes most easily:

**.npz** (`numpy.savez`), arrays (T steps, N objects)::

    robot          (T, 2)     end-effector x, y, m
    nominal        (T, 2)     the move the controller asked for at that step, m
    objects        (T, N, 4)  x, y, z (m), tilt (rad) of each object
    time           (T,)       optional: seconds of each state (increasing); without it the
                              steps are `control_period` apart
    control_period ()         optional: seconds per step when there is no `time` (default 0.04)
    sizes          (N, 2)     optional: radius and height of each object, m (a barrier that
                              reads the objects' geometry needs them)
    push_height    ()         optional: the pusher's height above the table, m
    goal           (2,)       optional: where the robot was going (the summary says how far)

**.csv**, one row per step, a header naming the columns::

    time, robot_x, robot_y, nominal_x, nominal_y, obj0_x, obj0_y, obj0_z, obj0_tilt, obj1_x, ...

with optional `obj<i>_radius`, `obj<i>_height` (read from the first row) and `push_height`
columns; `time` may be left out (the steps are then 0.04 s apart). A dataset's steps table
(Parquet, the exchange format of `dcbf dataset import`) is read too, its `action` column as the
nominal move (`read_recorded(path, episode=K)`).

`write_recorded` writes either file; `read_recorded(write_recorded(path, steps))` gives the
steps back.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dcbf_zoo.data.format import DEFAULT_CONTROL_PERIOD
from dcbf_zoo.data.steps import read_steps

SUFFIXES = (".npz", ".csv", ".parquet")


class RecordedStepsError(ValueError):
    """A steps file that cannot be read: names the file and the array or column."""


@dataclass
class RecordedSteps:
    """Recorded states of one episode (T steps, N objects), checked when made."""

    robot: np.ndarray
    """(T, 2)"""
    nominal: np.ndarray
    """(T, 2)"""
    objects: np.ndarray
    """(T, N, 4)"""
    time: np.ndarray | None = None
    """(T,) seconds, increasing; None: the steps are `control_period` apart."""
    control_period: float = DEFAULT_CONTROL_PERIOD
    sizes: np.ndarray | None = None
    """(N, 2) radius, height, m."""
    push_height: float | None = None
    goal: np.ndarray | None = None
    """(2,)"""
    where: str = "recorded steps"
    """The file they came from, for errors."""

    def __post_init__(self) -> None:
        self.robot = self._array("robot", self.robot, (None, 2))
        steps = len(self.robot)
        self.nominal = self._array("nominal", self.nominal, (steps, 2))
        self.objects = self._array("objects", self.objects, (steps, None, 4))
        n = self.objects.shape[1]
        if self.time is not None:
            self.time = self._array("time", self.time, (steps,))
            if steps > 1 and not np.all(np.diff(self.time) > 0):
                raise RecordedStepsError(f"{self.where}: time must increase from step to step")
        if self.sizes is not None:
            self.sizes = self._array("sizes", self.sizes, (n, 2))
        if self.goal is not None:
            self.goal = self._array("goal", self.goal, (2,))
        for name in ("control_period", "push_height"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
                raise RecordedStepsError(f"{self.where}: {name}={value!r}; expected a positive number of {'seconds' if name == 'control_period' else 'metres'}")
        if steps == 0:
            raise RecordedStepsError(f"{self.where}: no steps; expected at least one")

    def _array(self, name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise RecordedStepsError(f"{self.where}: {name} is not numeric; expected {_shape(shape)} numbers") from None
        if array.ndim != len(shape) or any(want is not None and got != want for got, want in zip(array.shape, shape)):
            raise RecordedStepsError(f"{self.where}: {name} has shape {array.shape}; expected {_shape(shape)}")
        return array

    @property
    def n_steps(self) -> int:
        return len(self.robot)

    @property
    def period(self) -> float:
        """Seconds per step: the median step of `time`, or `control_period`."""
        if self.time is not None and len(self.time) > 1:
            return float(np.median(np.diff(self.time)))
        return float(self.control_period)


def _shape(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


# -- writing -------------------------------------------------------------------------------


def write_recorded(path: str | Path, steps: RecordedSteps) -> Path:
    """Write `steps` as .npz or .csv (by the suffix of `path`); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        arrays = {"robot": steps.robot, "nominal": steps.nominal, "objects": steps.objects, "control_period": np.float64(steps.control_period)}
        for name in ("time", "sizes", "goal", "push_height"):
            if getattr(steps, name) is not None:
                arrays[name] = np.asarray(getattr(steps, name), dtype=np.float64)
        with open(path, "wb") as out:
            np.savez(out, **arrays)
        return path
    if path.suffix == ".csv":
        _write_csv(path, steps)
        return path
    raise RecordedStepsError(f"{path}: expected a file name ending in .npz or .csv")


def _write_csv(path: Path, steps: RecordedSteps) -> None:
    n = steps.objects.shape[1]
    time = steps.time if steps.time is not None else np.arange(steps.n_steps) * steps.control_period
    header = ["time", "robot_x", "robot_y", "nominal_x", "nominal_y"]
    header += [f"obj{i}_{c}" for i in range(n) for c in ("x", "y", "z", "tilt")]
    columns = [time[:, None], steps.robot, steps.nominal, steps.objects.reshape(steps.n_steps, -1)]
    if steps.sizes is not None:
        header += [f"obj{i}_{c}" for i in range(n) for c in ("radius", "height")]
        columns.append(np.tile(steps.sizes.reshape(1, -1), (steps.n_steps, 1)))
    if steps.push_height is not None:
        header.append("push_height")
        columns.append(np.full((steps.n_steps, 1), steps.push_height))
    table = np.concatenate(columns, axis=1)
    with open(path, "w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(header)
        writer.writerows([repr(float(v)) for v in row] for row in table)  # repr: every bit of a float64 back


# -- reading -------------------------------------------------------------------------------


def read_recorded(path: str | Path, episode: int = 0) -> RecordedSteps:
    """The steps in `path` (.npz, .csv, or a Parquet steps table's `episode`-th episode)."""
    path = Path(path)
    if not path.exists():
        raise RecordedStepsError(f"{path}: no such file; expected recorded steps ({', '.join(SUFFIXES)})")
    if path.suffix == ".npz":
        return _read_npz(path)
    if path.suffix == ".csv":
        return _read_csv(path)
    if path.suffix == ".parquet" or path.is_dir():
        return _read_steps_table(path, episode)
    raise RecordedStepsError(
        f"{path}: expected recorded steps in a {', '.join(SUFFIXES)} file (the docstring of dcbf_zoo.evaluation.recorded_steps has the columns)"
    )


NPZ_ARRAYS = ("robot", "nominal", "objects", "time", "control_period", "sizes", "push_height", "goal")


def _read_npz(path: Path) -> RecordedSteps:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as error:  # a truncated or foreign file: zipfile, OSError, ValueError
        raise RecordedStepsError(f"{path}: not a readable .npz ({type(error).__name__}: {error})") from None
    missing = [name for name in ("robot", "nominal", "objects") if name not in arrays]
    unknown = sorted(set(arrays) - set(NPZ_ARRAYS))
    if missing or unknown:
        raise RecordedStepsError(
            f"{path}: " + (f"no array {', '.join(missing)}" if missing else f"unknown array(s) {', '.join(unknown)}")
            + f"; expected robot, nominal, objects (and optionally {', '.join(NPZ_ARRAYS[3:])})"
        )
    scalar = lambda name: float(arrays[name]) if name in arrays else None  # noqa: E731
    return RecordedSteps(
        robot=arrays["robot"], nominal=arrays["nominal"], objects=arrays["objects"], time=arrays.get("time"),
        control_period=scalar("control_period") or DEFAULT_CONTROL_PERIOD, sizes=arrays.get("sizes"),
        push_height=scalar("push_height"), goal=arrays.get("goal"), where=str(path),
    )


OBJECT_COLUMN = re.compile(r"obj(\d+)_(x|y|z|tilt|radius|height)$")
PLAIN_COLUMNS = ("time", "robot_x", "robot_y", "nominal_x", "nominal_y", "push_height")


def _read_csv(path: Path) -> RecordedSteps:
    with open(path, newline="") as source:
        rows = list(csv.reader(source))
    if len(rows) < 2:
        raise RecordedStepsError(f"{path}: a header and at least one row expected")
    header = [name.strip() for name in rows[0]]
    for name in header:
        if name not in PLAIN_COLUMNS and not OBJECT_COLUMN.match(name):
            raise RecordedStepsError(f"{path}: unknown column {name!r}; expected {', '.join(PLAIN_COLUMNS)} and obj<i>_x, _y, _z, _tilt (_radius, _height)")
    try:
        table = np.array([[float(v) for v in row] for row in rows[1:]], dtype=np.float64)
    except ValueError as error:
        raise RecordedStepsError(f"{path}: a value that is not a number ({error})") from None
    if table.shape[1] != len(header):
        raise RecordedStepsError(f"{path}: rows of {table.shape[1]} values under a header of {len(header)} columns")
    at = {name: k for k, name in enumerate(header)}
    for name in ("robot_x", "robot_y", "nominal_x", "nominal_y"):
        if name not in at:
            raise RecordedStepsError(f"{path}: no column {name}")
    n = 1 + max((int(OBJECT_COLUMN.match(name).group(1)) for name in header if OBJECT_COLUMN.match(name)), default=-1)
    col = lambda name: table[:, _column(at, name, path)]  # noqa: E731
    objects = np.zeros((len(table), n, 4))
    for i in range(n):
        objects[:, i] = np.column_stack([col(f"obj{i}_{c}") for c in ("x", "y", "z", "tilt")])
    sizes = None
    if any(name.endswith("_radius") for name in header):
        sizes = np.stack([[col(f"obj{i}_radius")[0], col(f"obj{i}_height")[0]] for i in range(n)])
    return RecordedSteps(
        robot=np.column_stack([col("robot_x"), col("robot_y")]), nominal=np.column_stack([col("nominal_x"), col("nominal_y")]),
        objects=objects, time=col("time") if "time" in at else None, sizes=sizes,
        push_height=float(col("push_height")[0]) if "push_height" in at else None, where=str(path),
    )


def _column(at: dict[str, int], name: str, path: Path) -> int:
    if name not in at:
        raise RecordedStepsError(f"{path}: no column {name}")
    return at[name]


def _read_steps_table(path: Path, episode: int) -> RecordedSteps:
    """Episode `episode` (counted in the order episodes appear) of a dataset steps table."""
    table = read_steps(path)
    starts = list(table.starts) + [len(table.episode)]
    if not 0 <= episode < len(starts) - 1:
        raise RecordedStepsError(f"{path}: episode {episode}; the table has episodes 0 to {len(starts) - 2}")
    rows = slice(starts[episode], starts[episode + 1])
    n = table.n_objects[rows]
    first = int(np.sum(table.n_objects[: rows.start]))
    objects = table.objects[first : first + int(n.sum())].reshape(len(n), int(n[0]), 4)
    sizes = table.sizes[first : first + int(n[0])]
    push = table.push_height[rows]
    return RecordedSteps(
        robot=table.robot[rows], nominal=table.action[rows], objects=objects, control_period=table.control_period,
        sizes=sizes, push_height=float(push[0]) if np.isfinite(push[0]) else None, where=f"{path} episode {episode}",
    )
