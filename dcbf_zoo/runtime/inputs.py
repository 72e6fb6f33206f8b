"""Reading a filter step's untrusted input: an array of the expected shape and real, finite,
bounded numbers, or the reason it is not (the filter turns that reason into the zero action).

One exception to "finite": an object row that is all NaN is how a perception system says it did
not see that object this step (`runtime.tracks`); a row only partly NaN, or infinite, is corrupt."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

BOUND = 1e4
"""Inputs beyond this many metres are treated as corrupt (they would also overflow float32)."""
TILT_RANGE = (-1e-6, math.pi + 1e-6)
"""rad: a tilt is the angle between an object's up and world z, so it lies in [0, pi] (to float
error); a negative tilt or one of several turns is a signed angle or a corrupt reading, not a tilt."""
HEIGHT_RANGE = (-2.0, 3.0)
"""m: an object's centre more than 2 m below the table's top or 3 m above it is not an object on the
table (an object knocked to the floor lies about 0.75 m below it); such a height is corrupt."""
TIME_BOUND = 1e10
"""s: a time stamp beyond this (three centuries; Unix time is 1.8e9) leaves no precision for a period."""


def _plausible(values: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(values)) and np.all(np.abs(values) <= BOUND))


def _plausible_objects(table: np.ndarray) -> bool:
    """Finite, within BOUND, and with heights and tilts an object on a table can have."""
    return _plausible(table) and (not table.size or _on_a_table(table.reshape(-1, 4)))


def _on_a_table(rows: np.ndarray) -> bool:
    """Whether every row (N >= 1, 4) of finite states has a height and a tilt an object on a table can have."""
    low, high = rows[:, 2:].min(axis=0), rows[:, 2:].max(axis=0)
    return bool(HEIGHT_RANGE[0] <= low[0] and high[0] <= HEIGHT_RANGE[1] and TILT_RANGE[0] <= low[1] and high[1] <= TILT_RANGE[1])


ROBOT_LAYOUT = "(2,): the end effector's planar x, y in metres"
ACTION_LAYOUT = "(2,): a planar step in metres"
OBJECTS_LAYOUT = "(N, 4): x, y, z, tilt per object"


def _is_pair(shape: tuple[int, ...]) -> bool:
    return shape == (2,)


def _is_object_table(shape: tuple[int, ...]) -> bool:
    # (0,) is how `[]` and an empty array arrive: no objects, which is valid
    return (len(shape) == 2 and shape[1] == 4) or shape == (0,)


def read_array(value: Any, name: str, shape_ok: Callable[[tuple[int, ...]], bool], layout: str) -> tuple[np.ndarray | None, str | None]:
    """`value` as a float64 array when it is real numbers of an accepted shape; else None and why."""
    try:
        array = np.asarray(value)
    except Exception as error:  # ragged sequences and objects numpy cannot convert: a reason, not a crash
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        return None, f"{name} cannot be read as one array ({reason}); expected {layout}"
    if array.dtype.kind not in "iuf":  # bools, complex, strings, objects: not coordinates
        return None, f"{name} has dtype {array.dtype}; expected real numbers of shape {layout}"
    if not shape_ok(array.shape):
        return None, f"{name} has shape {array.shape}; expected {layout}"
    return array.astype(np.float64), None


INPUTS = {
    "robot_xy": (_is_pair, ROBOT_LAYOUT, f"robot position is not a finite (2,) vector within {BOUND:g} m"),
    "objects": (
        _is_object_table,
        OBJECTS_LAYOUT,
        f"an object state is not finite, lies beyond {BOUND:g} m, has a tilt outside [0, pi] rad or a height outside "
        f"{HEIGHT_RANGE[0]:g}..{HEIGHT_RANGE[1]:g} m of the table (a row all NaN is an object not seen; a row partly NaN is corrupt)",
    ),
    "u_nom": (_is_pair, ACTION_LAYOUT, f"nominal action is not a finite (2,) vector within {BOUND:g} m"),
}
"""Each input of a step, by name: its accepted shapes, its layout, and the reason given when it is out of bounds."""


def read_input(value: Any, name: str) -> tuple[np.ndarray | None, str | None]:
    """The step input `name` as a float64 array and None, or None and why it cannot be read or trusted."""
    shape_ok, layout, implausible = INPUTS[name]
    array, reason = read_array(value, name, shape_ok, layout)
    if reason is None and not (_plausible_objects(_seen_rows(array)) if name == "objects" else _plausible(array)):
        return None, implausible
    return array, reason


def _seen_rows(table: np.ndarray) -> np.ndarray:
    """The rows (K, 4) of an object table that are not all NaN (the objects seen this step)."""
    rows = table.reshape(-1, 4)
    return rows[~np.all(np.isnan(rows), axis=1)]


def _fast(value: Any, columns: int) -> np.ndarray | None:
    """`value` itself when it is already a float64 array of shape (N, columns) (columns 0: (2,)) of
    finite numbers within BOUND, the common case of a control loop, checked in one pass; else None
    (and the full reading converts it, or says what is wrong)."""
    if type(value) is not np.ndarray or value.dtype != np.float64:
        return None
    shape = value.shape
    if not (shape == (2,) if columns == 0 else (len(shape) == 2 and shape[1] == columns)):
        return None
    if value.size and not np.max(np.abs(value)) <= BOUND:  # NaN and inf fail the comparison
        return None
    if columns == 4 and value.size and not _on_a_table(value):
        return None
    return value


def read_inputs(robot_xy: Any, objects: Any, u_nom: Any) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray] | None, str | None]:
    """(robot (2,), objects (N, 4), u_nom (2,)) as float64 arrays and None; or None and the first
    reason one of them cannot be read or trusted."""
    robot, table, u = _fast(robot_xy, 0), _fast(objects, 4), _fast(u_nom, 0)
    if robot is not None and table is not None and u is not None:
        return (robot.copy(), table.copy(), u.copy()), None
    arrays = []
    for value, name in zip((robot_xy, objects, u_nom), INPUTS):
        array, reason = read_input(value, name)
        if reason is not None:
            return None, reason
        arrays.append(array)
    robot, table, u = arrays
    return (robot, table.reshape(-1, 4), u), None


def read_extras(time: Any, sizes: Any, push_height: Any, n_objects: int) -> str | None:
    """Why the optional inputs of a step cannot be read, or None."""
    for name, value, bound in (("time", time, TIME_BOUND), ("push_height", push_height, BOUND)):
        number = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))
        if value is not None and not (number and math.isfinite(value) and abs(value) <= bound):
            unit = "seconds" if name == "time" else "metres"
            return f"{name}={value!r}; expected a real number of {unit} (not a bool), |{name}| <= {bound:g}"
    if sizes is not None:
        array, reason = read_array(sizes, "sizes", lambda shape: shape == (n_objects, 2) or (n_objects == 0 and shape == (0,)), f"({n_objects}, 2): radius, height per object")
        if reason is not None:
            return reason
        if not (np.all(np.isfinite(array)) and np.all(array >= 0) and np.all(array <= BOUND)):
            return f"sizes must be finite, non-negative metres; expected ({n_objects}, 2): radius, height per object"
    return None



def missing_geometry(features: tuple[str, ...], sizes: Any, push_height: float | None, n: int) -> str | None:
    """Why a barrier that reads each object's geometry (its object `features`) cannot judge this
    step, or None: a missing input is untrusted input, so the step gives the zero action rather
    than raising. With no objects there is nothing to judge, and nothing is missing."""
    if n == 0 or (sizes is not None and push_height is not None):
        return None
    missing = " and ".join(name for name, value in (("sizes", sizes), ("push_height", push_height)) if value is None)
    return (
        f"{missing} not given; this barrier reads each object's geometry (features {tuple(features)}): "
        "expected sizes=(N, 2) radius and height (m) and push_height (m above the table)"
    )


def geometry_of(sizes: Any, push_height: float | None, n: int) -> np.ndarray | None:
    """(N, 3) float32 radius, height and push height of each object (None without objects: there
    is nothing to encode)."""
    if n == 0:
        return None
    geometry = np.empty((n, 3), np.float32)
    geometry[:, :2] = np.asarray(sizes, dtype=np.float64).reshape(n, 2)
    geometry[:, 2] = float(push_height)
    return geometry
