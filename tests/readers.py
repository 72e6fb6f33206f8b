"""Every way the package reads a dataset, for tests that a bad one is refused by all of them
(importable: `tests/` is on pytest's pythonpath)."""

from __future__ import annotations

import pytest

from dcbf_zoo.data import DatasetError, TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.export import export_hf
from dcbf_zoo.data.info import format_info
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.training.datamodule import BarrierDataModule


def readers(root):
    """Every reader of the package, each a thunk that reads the newest version: open it, cut its
    transitions, show it, export it, relabel it, train on it."""
    return {
        "open_dataset": lambda: open_dataset(root),
        "build_transitions": lambda: build_transitions(open_dataset(root), TransitionConfig(history=4)),
        "info": lambda: format_info(root),
        "export-hf": lambda: export_hf(root, root.parent / "export", config=TransitionConfig(history=4)),
        "relabel": lambda: relabel(root, HoldLabelConfig(hold=3), progress=False),
        "training": lambda: BarrierDataModule(dataset=str(root), history=4).setup("fit"),
    }


def assert_every_reader_refuses(root, match):
    """Each reader raises DatasetError matching `match`, and none leaves an export behind."""
    for name, read in readers(root).items():
        with pytest.raises(DatasetError, match=match):
            read()
        assert not (root.parent / "export").exists(), name
