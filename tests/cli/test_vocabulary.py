"""One CLI vocabulary (issue 36): the same word for the same thing in every `dcbf` command, and
options generated from dataclasses rather than written out by hand."""

import argparse
import ast
from pathlib import Path

import pytest

import dcbf_zoo.cli
from dcbf_zoo.cli import build_parser, parse
from dcbf_zoo.cli.vocabulary import DEMO_SEED, EVALUATION_SEED, RECOMMENDED, TRAINING_SEED, VALIDATION_SEED

CLI = Path(dcbf_zoo.cli.__file__).parent


def leaves(parser: argparse.ArgumentParser, words: tuple[str, ...] = ()):
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        yield " ".join(words), parser
        return
    for name, child in groups[0].choices.items():
        yield from leaves(child, (*words, name))


COMMANDS = dict(leaves(build_parser()))


def flag(parser: argparse.ArgumentParser, name: str) -> argparse.Action | None:
    return next((a for a in parser._actions if name in a.option_strings), None)


def test_every_input_is_named_no_positional_arguments():
    assert {name: [a.dest for a in p._actions if not a.option_strings] for name, p in COMMANDS.items()} == {name: [] for name in COMMANDS}


def test_a_barrier_is_read_with_barrier_defaulting_to_recommended():
    reading = {name for name, p in COMMANDS.items() if flag(p, "--barrier")}
    assert {"demo", "render", "explain", "refine", "value-map", "calibrate", "export-onnx", "publish"} <= reading
    for name in reading - {"publish"}:
        default = flag(COMMANDS[name], "--barrier").default
        assert default in (RECOMMENDED, (RECOMMENDED,)), name
    assert flag(COMMANDS["publish"], "--barrier").required  # the name it publishes under: never a default


def test_objects_is_a_list_in_every_command():
    with_objects = {name: flag(p, "--objects").nargs for name, p in COMMANDS.items() if flag(p, "--objects")}
    assert set(with_objects) == {"demo", "render", "explain", "collect", "value-map", "calibrate", "benchmark"}
    assert set(with_objects.values()) == {"+"}


def test_seed_defaults_follow_the_one_rule():
    seeds = {name: flag(p, "--seed").default for name, p in COMMANDS.items() if flag(p, "--seed")}
    shown = dict.fromkeys(("demo", "render", "explain", "value-map"), DEMO_SEED)
    assert seeds == {"collect": TRAINING_SEED, "benchmark": EVALUATION_SEED, "calibrate": VALIDATION_SEED, "refine": 0, **shown}
    assert (TRAINING_SEED, EVALUATION_SEED, VALIDATION_SEED) == (0, 10_000, 20_000)


def test_no_command_group_has_a_single_child():
    groups = {name.split()[0] for name in COMMANDS if " " in name}
    assert {g: sum(n.startswith(g + " ") for n in COMMANDS) for g in groups} == {"dataset": 4}


def calls_and_functions():
    for path in sorted(CLI.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            yield path.name, node


def test_options_are_generated_not_hand_written():
    written = [f"{name}:{n.lineno}" for name, n in calls_and_functions() if isinstance(n, ast.Call) and getattr(n.func, "attr", "") == "add_argument"]
    # --debug and the generator's own call: a new option is a dataclass field with its docstring
    assert len(written) <= 2, written


def test_no_cli_function_is_over_60_lines():
    long = {f"{name}:{n.name}": n.end_lineno - n.lineno + 1 for name, n in calls_and_functions() if isinstance(n, ast.FunctionDef)}
    assert {k: v for k, v in long.items() if v > 60} == {}


@pytest.mark.parametrize(
    "old",
    [
        ["calibrate", "bottles4-initial"],
        ["export", "onnx", "recommended", "--out", "x"],
        ["plot", "value-map"],
        ["zoo", "list"],
        ["publish", "a.ckpt", "--name", "mine"],
        ["dataset", "info", "bottles-4"],
        ["dataset", "import", "steps.parquet", "--out", "d", "--license", "x", "--source", "y"],
        ["dataset", "export-hf", "--dataset", "d", "--out", "o", "--steps"],
    ],
    ids=lambda argv: " ".join(argv[:2]),
)
def test_the_old_spellings_are_refused_while_parsing(old, capsys):
    assert parse(old) == 2
    assert "error:" in capsys.readouterr().err
