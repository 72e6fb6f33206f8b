"""CLI options come from the config dataclasses: their defaults, their types, their docstrings."""

import argparse
from dataclasses import dataclass

import pytest

from dcbf_zoo.cli import build_parser
from dcbf_zoo.cli.options import add_fields, field_docs, from_args
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig
from dcbf_zoo.evaluation.calibrate import CalibrationConfig
from dcbf_zoo.refinement.round import RefineConfig


@dataclass(frozen=True)
class Toy:
    count: int
    """How many."""
    sizes: tuple[float, ...] = (0.1, 0.2)
    """Sizes, m."""
    pair: tuple[int, int] = (1, 2)
    fast: bool = False
    """Go fast."""
    name: str | None = None


def test_fields_become_options_with_their_types_defaults_and_docstrings():
    assert field_docs(Toy) == {"count": "How many.", "sizes": "Sizes, m.", "fast": "Go fast."}
    parser = argparse.ArgumentParser()
    add_fields(parser, Toy, flags={"count": "--n"})
    args = parser.parse_args(["--n", "3", "--sizes", "1", "2.5", "--pair", "4", "5", "--fast"])
    assert from_args(Toy, args) == Toy(count=3, sizes=(1.0, 2.5), pair=(4, 5), fast=True, name=None)
    assert from_args(Toy, parser.parse_args(["--n", "1"])) == Toy(count=1)
    with pytest.raises(SystemExit):
        parser.parse_args([])  # a field without a default is required
    assert "How many." in parser.format_help() and "(default: 0.1 0.2)" in parser.format_help()


def commands():
    parser = build_parser()
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


@pytest.mark.parametrize(
    "command, config, flags",
    [
        ("refine", RefineConfig, {}),
        ("calibrate", CalibrationConfig, {"counts": "objects"}),
        ("benchmark", BenchmarkConfig, {"counts": "objects", "methods": None}),
    ],
)
def test_each_command_defaults_are_its_config_dataclass_defaults(command, config, flags):
    sub = commands()[command]
    required = {"refine": ["--dataset", "d", "--barrier", "b"], "calibrate": ["--barrier", "b"], "benchmark": []}[command]
    args = sub.parse_args(required)
    default = config.__dataclass_fields__
    for name, f in default.items():
        if name in flags and flags[name] is None:
            continue
        assert tuple(getattr(args, name)) == f.default if isinstance(f.default, tuple) else getattr(args, name) == f.default, name
    docs = field_docs(config)
    assert docs and all(doc.split(" (")[0][:30] in " ".join(sub.format_help().split()) for doc in docs.values())
