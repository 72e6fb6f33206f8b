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

Every array holds real numbers (integers or floats; not text, booleans or complex numbers) and
a scalar is one number (shape ()); anything else is refused, naming the file and the array. A
file holds at most `MAX_STEPS` steps and `MAX_BYTES` of arrays (counted as the float64 they are
read as): an .npz is measured from its members' headers and its zip directory before any array
is read, a .csv from a count of its lines before any row is parsed (and again as they are).
"""

from __future__ import annotations

import array
import csv
import math
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib import format as npy

from dcbf_zoo.data.format import DEFAULT_CONTROL_PERIOD
from dcbf_zoo.data.steps import read_steps

SUFFIXES = (".npz", ".csv", ".parquet")
MAX_STEPS = 3_600_000
"""At most this many recorded steps: an hour at 1 kHz, 40 hours at the package's 25 Hz. (Replaying
that many still takes about two hours and 6 GB of explained steps, at some 2 ms and 1.8 kB a step
on four objects: the cap stops absurd files, not long ones.)"""
MAX_BYTES = 2 * 1024**3
"""At most this many bytes of recorded arrays, counted as the float64 they are read as: an hour at
1 kHz of 16 objects fits (robot, nominal, time and objects: 69 numbers a step)."""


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
            number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
            if value is not None and not (number and math.isfinite(value) and value > 0):
                raise RecordedStepsError(f"{self.where}: {name}={value!r}; expected a positive number of {'seconds' if name == 'control_period' else 'metres'}")
        if steps == 0:
            raise RecordedStepsError(f"{self.where}: no steps; expected at least one")
        if steps > MAX_STEPS:
            raise RecordedStepsError(f"{self.where}: {steps} steps; expected at most the cap of {MAX_STEPS} steps (an hour at 1 kHz)")

    def _array(self, name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
        try:
            numbers = np.asarray(value)
        except (TypeError, ValueError):
            raise RecordedStepsError(f"{self.where}: {name} is not numeric; expected {_shape(shape)} numbers") from None
        _check_numbers(self.where, name, numbers.dtype)
        numbers = numbers.astype(np.float64, copy=False)
        if numbers.ndim != len(shape) or any(want is not None and got != want for got, want in zip(numbers.shape, shape)):
            raise RecordedStepsError(f"{self.where}: {name} has shape {numbers.shape}; expected {_shape(shape)}")
        return numbers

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


NOT_NUMBERS = {"c": "complex numbers", "U": "text", "S": "text", "b": "booleans", "O": "Python objects", "V": "records", "M": "dates", "m": "time spans"}


def _check_numbers(where: str, name: str, dtype: np.dtype) -> None:
    """Refuse an array that does not hold real numbers: text would be parsed, complex numbers
    lose their imaginary parts, booleans read as 0 and 1, all silently, in a float64 cast."""
    if dtype.kind not in "fiu":
        what = NOT_NUMBERS.get(dtype.kind, "values that are not numbers")
        expected = "real numbers" if dtype.kind == "c" else "numbers stored as numbers (integers or floats)"
        raise RecordedStepsError(f"{where}: {name} holds {what} ({dtype}); expected {expected}")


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
STEP_ARRAYS = ("robot", "nominal", "objects", "time")
"""The arrays with one row a step."""
SCALARS = ("control_period", "push_height")


def _read_npz(path: Path) -> RecordedSteps:
    """The steps of an .npz, measured from its headers and checked against the caps before any
    array is read (an .npz cannot be memory-mapped: its members are read from the zip whole)."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = _npz_members(path, archive)
            _check_caps(path, members)
            arrays = {name: _read_member(path, archive, name, info) for name, (info, _, _) in members.items()}
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError) as error:  # a truncated or foreign file
        raise RecordedStepsError(f"{path}: not a readable .npz ({type(error).__name__}: {error})") from None
    return RecordedSteps(
        robot=arrays["robot"], nominal=arrays["nominal"], objects=arrays["objects"], time=arrays.get("time"),
        control_period=float(arrays["control_period"]) if "control_period" in arrays else DEFAULT_CONTROL_PERIOD,
        sizes=arrays.get("sizes"), push_height=float(arrays["push_height"]) if "push_height" in arrays else None,
        goal=arrays.get("goal"), where=str(path),
    )


def _npz_members(path: Path, archive: zipfile.ZipFile) -> dict[str, tuple[zipfile.ZipInfo, tuple[int, ...], np.dtype]]:
    """{array name: (its zip entry, shape, dtype)} from each member's .npy header, no data read;
    refuses members that are not our arrays, or do not hold real numbers."""
    members = {}
    for info in archive.infolist():
        name = info.filename.removesuffix(".npy")
        if name not in NPZ_ARRAYS or not info.filename.endswith(".npy"):
            raise RecordedStepsError(
                f"{path}: unknown array {info.filename!r}; expected robot, nominal, objects (and optionally {', '.join(NPZ_ARRAYS[3:])}) as .npy members"
            )
        if name in members:
            raise RecordedStepsError(f"{path}: {name} appears twice in the archive; expected each array once")
        shape, dtype = _npy_header(path, archive, name, info)
        _check_numbers(str(path), name, dtype)
        if name in SCALARS and shape != ():
            raise RecordedStepsError(f"{path}: {name} has shape {shape}; expected one number (shape ())")
        members[name] = (info, shape, dtype)
    missing = [name for name in ("robot", "nominal", "objects") if name not in members]
    if missing:
        raise RecordedStepsError(f"{path}: no array {', '.join(missing)}; expected robot, nominal, objects (and optionally {', '.join(NPZ_ARRAYS[3:])})")
    return members


def _npy_header(path: Path, archive: zipfile.ZipFile, name: str, info: zipfile.ZipInfo) -> tuple[tuple[int, ...], np.dtype]:
    try:
        with archive.open(info) as member:
            version = npy.read_magic(member)
            read = {(1, 0): npy.read_array_header_1_0, (2, 0): npy.read_array_header_2_0}.get(version)
            if read is None:
                raise ValueError(f".npy format version {version[0]}.{version[1]}; numbers are written in 1.0 or 2.0")
            shape, _, dtype = read(member)
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, NotImplementedError, RuntimeError) as error:  # RuntimeError: encrypted
        raise RecordedStepsError(f"{path}: {name} is not a readable .npy array ({type(error).__name__}: {error})") from None
    return tuple(shape), dtype


def _check_caps(path: Path, members: dict) -> None:
    """Refuse more than MAX_STEPS steps, or arrays that would take more than MAX_BYTES once read
    as float64 (or once unzipped, whichever is more)."""
    for name, (_, shape, _) in members.items():
        if name in STEP_ARRAYS and shape and shape[0] > MAX_STEPS:
            raise RecordedStepsError(
                f"{path}: {name} holds {shape[0]} steps (shape {shape}); expected at most the cap of {MAX_STEPS} steps (an hour at 1 kHz)"
            )
    size = {name: max(info.file_size, math.prod(shape) * max(dtype.itemsize, 8)) for name, (info, shape, dtype) in members.items()}
    largest = max(size, key=size.get)
    if sum(size.values()) > MAX_BYTES:
        raise RecordedStepsError(
            f"{path}: {largest} would take {size[largest] / 1e9:.1f} GB once read as float64 (shape {members[largest][1]}), "
            f"all arrays {sum(size.values()) / 1e9:.1f} GB; expected at most the cap of {MAX_BYTES / 1e9:.1f} GB of recorded arrays"
        )


def _read_member(path: Path, archive: zipfile.ZipFile, name: str, info: zipfile.ZipInfo) -> np.ndarray:
    try:
        with archive.open(info) as member:
            return npy.read_array(member, allow_pickle=False)
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, NotImplementedError, RuntimeError) as error:  # RuntimeError: encrypted  # a truncated member, a bad CRC
        raise RecordedStepsError(f"{path}: {name} is not a readable .npy array ({type(error).__name__}: {error})") from None


OBJECT_COLUMN = re.compile(r"obj(\d+)_(x|y|z|tilt|radius|height)$")
PLAIN_COLUMNS = ("time", "robot_x", "robot_y", "nominal_x", "nominal_y", "push_height")


def _read_csv(path: Path) -> RecordedSteps:
    try:
        with open(path, newline="") as source:
            header, table = _csv_table(path, csv.reader(source))
    except csv.Error as error:
        raise RecordedStepsError(f"{path}: not a readable .csv ({error})") from None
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


def _csv_table(path: Path, rows) -> tuple[list[str], np.ndarray]:
    """The header and the (T, columns) values of a CSV's rows, read one row at a time into float64
    and refused as soon as they pass the caps (a list of Python floats would take four times as much)."""
    header = [name.strip() for name in next(rows, [])]
    for name in header:
        if name not in PLAIN_COLUMNS and not OBJECT_COLUMN.match(name):
            raise RecordedStepsError(f"{path}: unknown column {name!r}; expected {', '.join(PLAIN_COLUMNS)} and obj<i>_x, _y, _z, _tilt (_radius, _height)")
    _check_csv_lines(path, len(header))
    values, n = array.array("d"), 0
    for row in rows:
        if len(row) != len(header):
            raise RecordedStepsError(f"{path}: row {n + 1} has {len(row)} values under a header of {len(header)} columns")
        n += 1
        if n > MAX_STEPS or (n * len(header)) * 8 > MAX_BYTES:
            raise RecordedStepsError(
                f"{path}: more than {n - 1} rows of {len(header)} columns; expected at most the cap of {MAX_STEPS} steps "
                f"(an hour at 1 kHz) and {MAX_BYTES / 1e9:.1f} GB of recorded arrays"
            )
        try:
            values.extend(float(v) for v in row)
        except ValueError as error:
            raise RecordedStepsError(f"{path}: row {n}: a value that is not a number ({error})") from None
    if not header or n == 0:
        raise RecordedStepsError(f"{path}: a header and at least one row expected")
    return header, np.frombuffer(values, dtype=np.float64).reshape(n, len(header))


def _check_csv_lines(path: Path, columns: int) -> None:
    """Refuse a CSV whose lines alone pass the caps, from a count of its newlines (a gigabyte in
    about a second), before any row is parsed: a row is at least a line (a value with a newline in
    it is no number), so more lines than the cap allows means too many rows or a bad value."""
    lines, chunk = 0, 1 << 20
    with open(path, "rb") as source:
        while block := source.read(chunk):
            lines += block.count(b"\n")
            if lines - 1 > MAX_STEPS or (lines - 1) * columns * 8 > MAX_BYTES:
                raise RecordedStepsError(
                    f"{path}: more than {lines - 1} lines under the header, of {columns} columns; expected at most the cap of "
                    f"{MAX_STEPS} steps (an hour at 1 kHz) and {MAX_BYTES / 1e9:.1f} GB of recorded arrays"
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
