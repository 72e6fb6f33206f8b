"""Versioned Zarr datasets: storage, versions and deltas, transitions, collection, validation, export."""

from dcbf_zoo.data.dataset import DatasetVersion, Part, open_dataset
from dcbf_zoo.data.format import (
    FORMAT_VERSION,
    DatasetError,
    DatasetLockedError,
    FormatVersionError,
    VersionNotFoundError,
)
from dcbf_zoo.data.transitions import TransitionConfig, TransitionSet, build_transitions, cut_windows, window_rows

__all__ = [
    "FORMAT_VERSION",
    "DatasetError",
    "DatasetLockedError",
    "DatasetVersion",
    "FormatVersionError",
    "Part",
    "TransitionConfig",
    "TransitionSet",
    "VersionNotFoundError",
    "build_transitions",
    "cut_windows",
    "open_dataset",
    "window_rows",
]
