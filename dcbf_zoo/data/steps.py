"""The steps table: episodes as one row per control step, the exchange format with other sources.

Its columns are `format.STEPS_COLUMNS` (documented in `dcbf_zoo.data.format` and the README).
`read_steps(src)` reads a Parquet file, a folder of Parquet files or a Hugging Face `datasets`
folder (`save_to_disk`) and checks every row, vectorised: a bad row is refused with its row
number and column named (`StepsTableError`), before anything is written. `parse_steps` turns a
checked table into part arrays, one per object count (a part holds one N), in the format of
`dcbf_zoo.data.format`. `steps_table(version)` writes any of our dataset versions as such a
table, so that export and import round-trip: the transitions cut from an imported export are
the original's, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dcbf_zoo.data.format import DEFAULT_CONTROL_PERIOD, EPISODE_PARAMS, LIBRARY_DEFAULTS, STEPS_COLUMNS, DatasetError
from dcbf_zoo.data.store import PartArrays, empty_overrides, transition_rows
from dcbf_zoo.data.transitions import label_grid
from dcbf_zoo.data.validate import BOUND_M

REQUIRED = tuple(name for name, (_, need) in STEPS_COLUMNS.items() if need == "required")
STEPS_FILE = "steps.parquet"
"""The file `export-hf --steps --parquet` writes into its folder."""


class StepsTableError(DatasetError):
    """A steps table that cannot be imported: names the row and the column."""


@dataclass
class StepsTable:
    """A checked steps table as numpy arrays (R rows, n_r objects in row r, O = sum of n_r)."""

    episode: np.ndarray
    """(R,) int64 the row's episode, numbered 0, 1, ... in the order episodes appear."""
    step: np.ndarray
    """(R,) int64"""
    robot: np.ndarray
    """(R, 2)"""
    action: np.ndarray
    """(R, 2)"""
    n_objects: np.ndarray
    """(R,) int64 objects in each row."""
    objects: np.ndarray
    """(O, 4) every row's objects, row after row."""
    sizes: np.ndarray
    """(O, 2)"""
    push_height: np.ndarray
    """(R,) NaN where not recorded."""
    control_period: float
    labels: np.ndarray | None
    """(O,) int8 or None: the sample labels the source gave."""
    history_only: np.ndarray
    """(R,) bool"""

    @property
    def starts(self) -> np.ndarray:
        """First row of each episode."""
        return np.flatnonzero(np.r_[True, self.episode[1:] != self.episode[:-1]])


# -- reading ----------------------------------------------------------------------------


def load_table(src: str | Path):
    """The pyarrow table at `src`: a .parquet file, a folder of them, or a `save_to_disk` folder."""
    import pyarrow.parquet as pq

    path = Path(src)
    if not path.exists():
        raise StepsTableError(f"{path}: no such file or folder; expected a Parquet file or a Hugging Face datasets folder")
    if path.is_dir() and (path / "state.json").is_file():
        import datasets

        try:
            loaded = datasets.load_from_disk(str(path))
        except Exception as error:  # datasets raises several types for a folder it cannot read
            raise StepsTableError(f"{path}: not a readable datasets folder ({type(error).__name__}: {error})") from None
        if not isinstance(loaded, datasets.Dataset):
            raise StepsTableError(f"{path}: a DatasetDict of splits {sorted(loaded)}; expected one table of steps (pass one split's folder)")
        return loaded.with_format("arrow")[:]
    files = sorted(path.glob("*.parquet")) if path.is_dir() else [path]
    if not files:
        raise StepsTableError(f"{path}: a folder with no .parquet file and no datasets state.json; expected a steps table")
    try:
        tables = [pq.read_table(str(f)) for f in files]
    except Exception as error:  # pyarrow raises ArrowInvalid, OSError, ...
        raise StepsTableError(f"{files[0] if len(files) == 1 else path}: not a readable Parquet file ({type(error).__name__}: {error})") from None
    if len(tables) == 1:
        return tables[0]
    import pyarrow as pa

    try:
        return pa.concat_tables(tables)
    except Exception as error:
        raise StepsTableError(f"{path}: its Parquet files do not share one schema ({error})") from None


def read_steps(src: str | Path) -> StepsTable:
    """Load and check the steps table at `src`; StepsTableError names the first bad row and column."""
    return check_table(load_table(src), where=str(src))


def check_table(table, where: str = "steps table") -> StepsTable:
    """Every check of the steps table, vectorised; the first problem is raised with its row and column."""
    missing = [name for name in REQUIRED if name not in table.column_names]
    if missing:
        raise StepsTableError(
            f"{where}: no column {', '.join(missing)}; expected the columns {', '.join(REQUIRED)} "
            f"(and optionally {', '.join(n for n in STEPS_COLUMNS if n not in REQUIRED)})"
        )
    unknown = [name for name in table.column_names if name not in STEPS_COLUMNS]
    if unknown:  # a misspelt optional column (`lables`) would otherwise be dropped without a word
        raise StepsTableError(f"{where}: unknown column(s) {', '.join(unknown)}; the steps table's columns are {', '.join(STEPS_COLUMNS)}")
    rows = table.num_rows
    if rows == 0:
        raise StepsTableError(f"{where}: no rows; expected at least one episode of two steps")
    episode = _integers(table, "episode_index", where)
    step = _integers(table, "step", where)
    robot = _fixed(table, "robot", 2, where)
    action = _fixed(table, "action", 2, where)
    n_objects, objects = _nested(table, "objects", 4, where)
    n_sizes, sizes = _nested(table, "object_sizes", 2, where)
    bad = np.flatnonzero(n_sizes != n_objects)
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column object_sizes: {n_sizes[r]} objects, expected {n_objects[r]} (as in column objects)")
    episode_ids, starts = _episodes(episode, step, where)
    _per_episode_constant(n_objects, starts, episode_ids, where)
    _finite(objects, n_objects, "objects", where)
    _finite(sizes, n_objects, "object_sizes", where)
    _check_objects(objects, sizes, n_objects, starts, episode_ids, where)
    _bounded(robot, "robot", where)
    _bounded(action, "action", where)
    lengths = np.diff(np.r_[starts, rows])
    short = np.flatnonzero(lengths < 2)
    if len(short):
        e = int(short[0])
        raise StepsTableError(f"{where}: row {int(starts[e])}, column step: episode {episode[starts[e]]} has {lengths[e]} step, expected at least 2 (a transition needs the next step)")
    return StepsTable(
        episode=episode_ids,
        step=step,
        robot=robot,
        action=action,
        n_objects=n_objects,
        objects=objects,
        sizes=sizes,
        push_height=_push_height(table, where),
        control_period=_control_period(table, where),
        labels=_labels(table, n_objects, where),
        history_only=_history_only(table, starts, lengths, where),
    )


def _array(table, name: str):
    return table.column(name).combine_chunks()


def _null_row(array, name: str, where: str) -> None:
    if array.null_count:
        r = int(np.flatnonzero(array.is_null().to_numpy(zero_copy_only=False))[0])
        raise StepsTableError(f"{where}: row {r}, column {name}: empty (null), expected {STEPS_COLUMNS[name][0]}")


def _integers(table, name: str, where: str) -> np.ndarray:
    import pyarrow as pa

    array = _array(table, name)
    if not pa.types.is_integer(array.type):
        raise StepsTableError(f"{where}: column {name} has type {array.type}, expected integers")
    _null_row(array, name, where)
    return array.to_numpy(zero_copy_only=False).astype(np.int64)


def _lists(array, name: str, where: str):
    """(lengths (R,), the flattened values) of a list column of any arrow list type."""
    import pyarrow as pa
    import pyarrow.compute as pc

    t = array.type
    if not (pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t)):
        raise StepsTableError(f"{where}: column {name} has type {t}, expected {STEPS_COLUMNS[name][0]} per row (a list)")
    _null_row(array, name, where)
    return pc.list_value_length(array).to_numpy(zero_copy_only=False).astype(np.int64), pc.list_flatten(array)


def _floats(values, name: str, where: str, width: int, row_of) -> np.ndarray:
    import pyarrow as pa

    if not (pa.types.is_floating(values.type) or pa.types.is_integer(values.type)):
        raise StepsTableError(f"{where}: column {name} holds {values.type}, expected numbers")
    if values.null_count:
        k = int(np.flatnonzero(values.is_null().to_numpy(zero_copy_only=False))[0])
        raise StepsTableError(f"{where}: row {row_of(k // width)}, column {name}: an empty (null) value, expected numbers")
    return values.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, width)


def _fixed(table, name: str, width: int, where: str) -> np.ndarray:
    """(R, width) from a column of `width` numbers per row."""
    lengths, values = _lists(_array(table, name), name, where)
    bad = np.flatnonzero(lengths != width)
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column {name}: {lengths[r]} values, expected {width}")
    out = _floats(values, name, where, width, row_of=lambda i: i)
    nonfinite = np.flatnonzero(~np.isfinite(out).all(axis=1))
    if len(nonfinite):
        r = int(nonfinite[0])
        raise StepsTableError(f"{where}: row {r}, column {name}: {out[r].tolist()}, expected finite numbers")
    return out


def _nested(table, name: str, width: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(objects per row (R,), values (O, width)) from a column of N lists of `width` numbers per row."""
    counts, inner = _lists(_array(table, name), name, where)
    offsets = np.r_[0, np.cumsum(counts)]
    row_of = lambda k: int(np.searchsorted(offsets, k, side="right") - 1)  # noqa: E731 - the row of inner item k
    widths, values = _lists(inner, name, where)
    bad = np.flatnonzero(widths != width)
    if len(bad):
        k = int(bad[0])
        r = row_of(k)
        raise StepsTableError(f"{where}: row {r}, column {name}: object {k - offsets[r]} has {widths[k]} values, expected {width} ({STEPS_COLUMNS[name][0]})")
    return counts, _floats(values, name, where, width, row_of)


def _episodes(episode: np.ndarray, step: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(the row's episode numbered by appearance (R,), first row of each episode)."""
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    seen, first = np.unique(episode[starts], return_index=True)
    if len(seen) != len(starts):
        repeated = np.setdiff1d(np.arange(len(starts)), first)[0]
        earlier = int(first[np.searchsorted(seen, episode[starts[repeated]])])
        raise StepsTableError(
            f"{where}: row {int(starts[repeated])}, column episode_index: episode {episode[starts[repeated]]} again after other episodes "
            f"(its rows began at row {int(starts[earlier])}); expected each episode's rows together"
        )
    numbered = np.cumsum(np.r_[False, episode[1:] != episode[:-1]]).astype(np.int64)
    expected = np.arange(len(step)) - starts[numbered]
    bad = np.flatnonzero(step != expected)
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(
            f"{where}: row {r}, column step: step {step[r]} in episode {episode[r]}, expected {expected[r]} "
            "(each episode's steps 0, 1, 2, ... in order)"
        )
    return numbered, starts


def _per_episode_constant(n_objects: np.ndarray, starts: np.ndarray, numbered: np.ndarray, where: str) -> None:
    bad = np.flatnonzero(n_objects != n_objects[starts[numbered]])
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(
            f"{where}: row {r}, column objects: {n_objects[r]} objects, but its episode began with {n_objects[starts[numbered[r]]]} "
            f"at row {int(starts[numbered[r]])}; expected N fixed within an episode"
        )
    empty = np.flatnonzero(n_objects == 0)
    if len(empty):
        raise StepsTableError(f"{where}: row {int(empty[0])}, column objects: no objects, expected at least one")


def _object_rows(n_objects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row of each object entry (O,), offsets (R + 1,))."""
    offsets = np.r_[0, np.cumsum(n_objects)]
    return np.repeat(np.arange(len(n_objects)), n_objects), offsets


def _finite(values: np.ndarray, n_objects: np.ndarray, name: str, where: str) -> None:
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(bad):
        k = int(bad[0])
        rows, offsets = _object_rows(n_objects)
        r = int(rows[k])
        raise StepsTableError(f"{where}: row {r}, column {name}: object {k - offsets[r]} is {values[k].tolist()}, expected finite numbers")


def _bounded(values: np.ndarray, name: str, where: str, rows: np.ndarray | None = None, offsets: np.ndarray | None = None) -> None:
    bad = np.flatnonzero(np.abs(values).max(axis=1) > BOUND_M)
    if len(bad):
        k = int(bad[0])
        at = f"row {k}" if rows is None else f"row {int(rows[k])}, object {k - offsets[rows[k]]}"
        raise StepsTableError(f"{where}: {at}, column {name}: {values[k].tolist()}, expected metres on a table (|value| <= {BOUND_M:g})")


def _check_objects(objects: np.ndarray, sizes: np.ndarray, n_objects: np.ndarray, starts: np.ndarray, numbered: np.ndarray, where: str) -> None:
    rows, offsets = _object_rows(n_objects)
    _bounded(objects[:, :3], "objects", where, rows, offsets)
    tilt = objects[:, 3]
    bad = np.flatnonzero((tilt < 0) | (tilt > math.pi))
    if len(bad):
        k = int(bad[0])
        r = int(rows[k])
        raise StepsTableError(f"{where}: row {r}, column objects: object {k - offsets[r]} has tilt {tilt[k]:.4f} rad, expected radians in [0, pi]")
    bad = np.flatnonzero(~((sizes > 0) & (sizes <= BOUND_M)).all(axis=1))
    if len(bad):
        k = int(bad[0])
        r = int(rows[k])
        raise StepsTableError(f"{where}: row {r}, column object_sizes: object {k - offsets[r]} is {sizes[k].tolist()}, expected a positive radius and height in metres")
    # each object keeps its size through its episode: compare with the episode's first row
    first = offsets[starts[numbered[rows]]] + (np.arange(len(rows)) - offsets[rows])
    bad = np.flatnonzero((sizes != sizes[first]).any(axis=1))
    if len(bad):
        k = int(bad[0])
        r = int(rows[k])
        raise StepsTableError(
            f"{where}: row {r}, column object_sizes: object {k - offsets[r]} is {sizes[k].tolist()}, but {sizes[first[k]].tolist()} "
            f"at its episode's first row {int(starts[numbered[r]])}; expected each object's size fixed within an episode"
        )


def _optional_floats(table, name: str, where: str) -> np.ndarray | None:
    import pyarrow as pa

    if name not in table.column_names:
        return None
    array = _array(table, name)
    if not (pa.types.is_floating(array.type) or pa.types.is_integer(array.type)):
        raise StepsTableError(f"{where}: column {name} has type {array.type}, expected a number per row")
    return array.to_numpy(zero_copy_only=False).astype(np.float64)  # a null reads as NaN


def _push_height(table, where: str) -> np.ndarray:
    values = _optional_floats(table, "push_height", where)
    if values is None:
        return np.full(table.num_rows, np.nan)
    bad = np.flatnonzero(~np.isnan(values) & ~((values >= 0) & (values <= BOUND_M)))
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column push_height: {values[r]}, expected metres above the table (>= 0; empty where not recorded)")
    return values


def _control_period(table, where: str) -> float:
    values = _optional_floats(table, "control_period", where)
    if values is None:
        return DEFAULT_CONTROL_PERIOD
    bad = np.flatnonzero(~((values > 0) & (values <= 10)))
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column control_period: {values[r]}, expected seconds in (0, 10]")
    differ = np.flatnonzero(values != values[0])
    if len(differ):
        r = int(differ[0])
        raise StepsTableError(
            f"{where}: row {r}, column control_period: {values[r]} s, but {values[0]} s at row 0; expected one control period "
            "for the whole table (a dataset has one: import each period as its own dataset)"
        )
    return float(values[0])


def _labels(table, n_objects: np.ndarray, where: str) -> np.ndarray | None:
    import pyarrow as pa

    if "labels" not in table.column_names:
        return None
    counts, values = _lists(_array(table, "labels"), "labels", where)
    bad = np.flatnonzero(counts != n_objects)
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column labels: {counts[r]} labels, expected {n_objects[r]} (one per object)")
    if not pa.types.is_integer(values.type) and not pa.types.is_boolean(values.type):
        raise StepsTableError(f"{where}: column labels holds {values.type}, expected integers 0 (safe) or 1 (unsafe)")
    rows, offsets = _object_rows(n_objects)
    if values.null_count:
        k = int(np.flatnonzero(values.is_null().to_numpy(zero_copy_only=False))[0])
        raise StepsTableError(f"{where}: row {int(rows[k])}, column labels: object {k - offsets[rows[k]]} is empty (null), expected 0 or 1")
    labels = values.to_numpy(zero_copy_only=False).astype(np.int64)
    bad = np.flatnonzero((labels != 0) & (labels != 1))
    if len(bad):
        k = int(bad[0])
        raise StepsTableError(f"{where}: row {int(rows[k])}, column labels: object {k - offsets[rows[k]]} is {labels[k]}, expected 0 (safe) or 1 (unsafe)")
    return labels.astype(np.int8)


def _history_only(table, starts: np.ndarray, lengths: np.ndarray, where: str) -> np.ndarray:
    import pyarrow as pa

    if "history_only" not in table.column_names:
        return np.zeros(table.num_rows, bool)
    array = _array(table, "history_only")
    if not pa.types.is_boolean(array.type):
        raise StepsTableError(f"{where}: column history_only has type {array.type}, expected true or false per row")
    _null_row(array, "history_only", where)
    flags = array.to_numpy(zero_copy_only=False).astype(bool)
    context = np.add.reduceat(flags.astype(np.int64), starts)
    first_row = np.zeros(len(flags), bool)
    first_row[starts] = True
    bad = np.flatnonzero(flags & ~first_row & ~np.r_[True, flags[:-1]])  # history after a row that was not
    if len(bad):
        r = int(bad[0])
        raise StepsTableError(f"{where}: row {r}, column history_only: true after a row that was not; expected history-only rows only at an episode's start")
    full = np.flatnonzero(context >= lengths - 1)
    if len(full):
        r = int(starts[full[0]])
        raise StepsTableError(f"{where}: row {r}, column history_only: the episode has no transition left; expected at least its last two rows not history-only")
    return flags


# -- to part arrays ---------------------------------------------------------------------


def parse_steps(table: StepsTable, first_part: int) -> list[PartArrays]:
    """Part arrays of a checked table, one per object count in the order they first appear;
    the k-th will be part `first_part + k` of its dataset (its label overrides are keyed so)."""
    starts = table.starts
    counts = table.n_objects[starts]
    rows, offsets = _object_rows(table.n_objects)
    parts = []
    for k, n in enumerate(dict.fromkeys(counts.tolist())):
        mine = np.repeat(counts == n, np.diff(np.r_[starts, len(table.episode)]))
        parts.append(_part(table, mine, n, first_part + k, offsets))
    return parts


def _part(table: StepsTable, mine: np.ndarray, n: int, part_index: int, offsets: np.ndarray) -> PartArrays:
    rows = np.flatnonzero(mine)
    object_entries = (offsets[rows][:, None] + np.arange(n)).ravel()
    objects = table.objects[object_entries].reshape(len(rows), n, 4)
    sizes = table.sizes[object_entries].reshape(len(rows), n, 2)
    episode = table.episode[rows]
    first = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[first[1:], len(rows)].astype(np.int64)
    last = ends - 1
    action = table.action[rows].copy()
    action[last] = 0.0  # the format's action at an episode's last step
    context = np.add.reduceat(table.history_only[rows].astype(np.int64), first)
    arrays = {
        "steps/robot": table.robot[rows],
        "steps/action": action,
        "steps/objects": objects,
        "steps/sim_state": np.zeros((len(rows), 0)),
        "steps/push_height": table.push_height[rows],
        "episodes/ends": ends,
        "episodes/seed": np.full(len(first), -1, np.int64),
        "episodes/n_objects": np.full(len(first), n, np.int64),
        "episodes/start": table.robot[rows[first]],
        "episodes/goal": table.robot[rows[last]],  # the table has no goal: where the robot ended stands in
        "episodes/positions": objects[first, :, :2],
        "episodes/radius": sizes[first, :, 0],
        "episodes/height": sizes[first, :, 1],
        "episodes/origin_part": np.full(len(first), -1, np.int64),
        "episodes/origin_step": np.full(len(first), -1, np.int64),
        "episodes/context": context.astype(np.int64),
        **{f"episodes/{name}": np.full((len(first), n), np.nan) for name in EPISODE_PARAMS if name not in ("radius", "height")},
        **{name: np.full((len(first), n), value) for name, value in LIBRARY_DEFAULTS.items()},  # no library model: generated, unturned
    }
    arrays.update(_overrides(table, rows, objects, ends, context, part_index, object_entries, n))
    return PartArrays(arrays)


def _overrides(table: StepsTable, rows, objects, ends, context, part_index: int, object_entries, n: int) -> dict[str, np.ndarray]:
    """Where the table's own labels differ from the labels by tilt: overrides of this part."""
    if table.labels is None:
        return empty_overrides()
    given = table.labels[object_entries].reshape(len(rows), n)
    no_overrides = {k.removeprefix("overrides/"): v for k, v in empty_overrides().items()}
    by_tilt = label_grid(objects, part_index, no_overrides)
    steps = transition_rows(ends, context)
    step, obj = np.nonzero(given[steps] != by_tilt[steps])
    return {
        "overrides/part": np.full(len(step), part_index, np.int64),
        "overrides/step": steps[step].astype(np.int64),
        "overrides/object": obj.astype(np.int64),
        "overrides/label": given[steps[step], obj].astype(np.int8),
    }


# -- writing ----------------------------------------------------------------------------


def steps_table(version, labels: bool = True):
    """The steps table of a dataset version (a pyarrow Table): every episode of its parts, episode
    indices counted across parts; `labels` adds each sample's label at that version (label
    overrides included) so that a relabelled version round-trips too."""
    import pyarrow as pa

    overrides = version.overrides()
    tables, episode_base = [], 0
    for part in version.parts:
        if part.n_steps == 0:
            continue
        tables.append(_part_table(pa, part, overrides, episode_base, labels))
        episode_base += part.n_episodes
    if not tables:
        raise DatasetError(f"{version.root}@{version.version}: no episodes to write")
    return pa.concat_tables(tables)


def _part_table(pa, part, overrides, episode_base: int, labels: bool):
    ends = part.ends
    n_steps, n = part.n_steps, part.n_objects
    starts = np.r_[0, ends[:-1]]
    lengths = np.diff(np.r_[0, ends])
    episode = np.repeat(np.arange(len(ends)), lengths)
    step = np.arange(n_steps) - starts[episode]
    context = part.read("episodes/context")
    sizes = np.stack([part.read("episodes/radius"), part.read("episodes/height")], axis=-1)[episode]  # (S, N, 2)
    columns = {
        "episode_index": pa.array(episode + episode_base, pa.int64()),
        "step": pa.array(step, pa.int64()),
        "robot": _fixed_list(pa, part.read("steps/robot"), 2),
        "action": _fixed_list(pa, part.read("steps/action"), 2),
        "objects": _object_lists(pa, part.read("steps/objects"), 4),
        "object_sizes": _object_lists(pa, sizes, 2),
        "push_height": pa.array(part.read("steps/push_height"), pa.float64()),
        "control_period": pa.array(np.full(n_steps, part.control_period), pa.float64()),
    }
    if labels:
        grid = label_grid(part.read("steps/objects"), part.index, overrides)
        grid[ends - 1] = 0  # an episode's last step is no sample
        flat = pa.array(grid.ravel(), pa.int8())
        columns["labels"] = pa.ListArray.from_arrays(pa.array(np.arange(0, n_steps * n + 1, n), pa.int32()), flat)
    columns["history_only"] = pa.array(step < context[episode], pa.bool_())
    return pa.table(columns)


def _fixed_list(pa, values: np.ndarray, width: int):
    return pa.FixedSizeListArray.from_arrays(pa.array(np.ascontiguousarray(values, np.float64).ravel()), width)


def _object_lists(pa, values: np.ndarray, width: int):
    """(S, N, width) -> a list (N per row) of fixed-size lists."""
    s, n = values.shape[:2]
    inner = _fixed_list(pa, values.reshape(s * n, width), width)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, s * n + 1, n), pa.int32()), inner)


def write_steps(version, out: str | Path, parquet: bool = False) -> tuple[Path, int]:
    """Write `version`'s steps table to `out`: a `save_to_disk` folder, or `out/steps.parquet`.
    Returns (what was written, rows)."""
    table = steps_table(version)
    out = Path(out)
    if parquet:
        import pyarrow.parquet as pq

        out.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, str(out / STEPS_FILE))
        return out / STEPS_FILE, table.num_rows
    import datasets

    dataset = datasets.Dataset(table)
    dataset.info.description = f"{version.name} version {version.version} ({version.checksum}): steps table of dcbf_zoo"
    dataset.save_to_disk(str(out))
    return out, table.num_rows
