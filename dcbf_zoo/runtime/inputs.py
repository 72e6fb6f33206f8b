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


def _plausible(values: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(values)) and np.all(np.abs(values) <= BOUND))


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
        f"an object state is not finite or lies beyond {BOUND:g} m (a row all NaN is an object not seen; a row partly NaN is corrupt)",
    ),
    "u_nom": (_is_pair, ACTION_LAYOUT, f"nominal action is not a finite (2,) vector within {BOUND:g} m"),
}
"""Each input of a step, by name: its accepted shapes, its layout, and the reason given when it is out of bounds."""


def read_input(value: Any, name: str) -> tuple[np.ndarray | None, str | None]:
    """The step input `name` as a float64 array and None, or None and why it cannot be read or trusted."""
    shape_ok, layout, implausible = INPUTS[name]
    array, reason = read_array(value, name, shape_ok, layout)
    if reason is None and not _plausible(_seen_rows(array) if name == "objects" else array):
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
    for name, value in (("time", time), ("push_height", push_height)):
        if value is not None and not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)):
            return f"{name}={value!r}; expected a finite number of {'seconds' if name == 'time' else 'metres'}"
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
