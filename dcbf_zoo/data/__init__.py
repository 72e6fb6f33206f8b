"""Versioned Zarr datasets: storage, versions and deltas, transitions, collection, validation, export, and steps tables in and out."""

from dcbf_zoo.data.dataset import DatasetVersion, Part, open_dataset
from dcbf_zoo.data.format import (
    FORMAT_VERSION,
    DatasetError,
    DatasetLockedError,
    FormatVersionError,
    VersionNotFoundError,
)
from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.steps import StepsTableError, read_steps, steps_table, write_steps
from dcbf_zoo.data.transitions import TransitionConfig, TransitionSet, build_transitions, cut_windows, window_rows

__all__ = [
    "FORMAT_VERSION",
    "DatasetError",
    "DatasetLockedError",
    "DatasetVersion",
    "FormatVersionError",
    "Part",
    "StepsTableError",
    "TransitionConfig",
    "TransitionSet",
    "VersionNotFoundError",
    "build_transitions",
    "cut_windows",
    "import_steps",
    "open_dataset",
    "read_steps",
    "steps_table",
    "window_rows",
    "write_steps",
]
