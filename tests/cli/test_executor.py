"""Every rollout command takes one executor option set and hands the Executor to the package."""

from __future__ import annotations

import functools
import importlib.util

import pytest

from dcbf_zoo.cli import commands, main
from dcbf_zoo.evaluation import benchmark
from dcbf_zoo.jobs import Executor

ROLLOUT_COMMANDS = {
    # command line (before the executor options), the function it hands the executor to
    "collect": (["collect", "--out", "{tmp}/ds", "--episodes", "2", "--quiet"], (commands, "collect")),
    "relabel": (["relabel", "--dataset", "{tmp}/ds", "--quiet"], (commands, "relabel")),
    "refine": (["refine", "--dataset", "{tmp}/ds", "--barrier", "bottles4-initial", "--quiet"], (commands, "refine")),
    "calibrate": (["calibrate", "--barrier", "bottles4-initial", "--quiet"], (commands, "calibrate")),
    "benchmark": (["benchmark", "--methods", "do_nothing", "--out", "{tmp}/bench", "--quiet"], (benchmark, "run_benchmark")),
}


class Handed(Exception):
    """Raised by the stand-in once it has seen what the command handed over."""


@pytest.mark.parametrize("command", sorted(ROLLOUT_COMMANDS))
@pytest.mark.parametrize(
    "options, expected",
    [
        ([], Executor()),
        (["--workers", "2", "--executor", "local"], Executor("local")),
        (["--executor", "ray", "--address", "auto", "--retries", "1"], Executor("ray", "auto", 1)),
        (["--executor", "ray", "--address", "ray://head:10001"], Executor("ray", "ray://head:10001")),
    ],
)
def test_every_rollout_command_hands_its_executor_to_the_package(command, options, expected, tmp_path, monkeypatch, capsys):
    if expected.kind == "ray" and importlib.util.find_spec("ray") is None:
        pytest.skip('ray is not installed: pip install "dcbf_zoo[ray]" (make setup installs it)')
    argv, (module, name) = ROLLOUT_COMMANDS[command]
    seen = []

    @functools.wraps(getattr(module, name))  # its signature: the command reads its --workers default there
    def stand_in(*args, **kwargs):
        seen.append(kwargs["executor"])
        raise Handed

    monkeypatch.setattr(module, name, stand_in)
    # no cluster here to connect to: what is checked is what the command hands over
    monkeypatch.setattr(Executor, "connect", lambda self, workers: None)
    assert main([a.format(tmp=tmp_path) for a in argv] + options) == 2  # the stand-in's "error"
    assert seen == [expected]
    assert "Handed" in capsys.readouterr().err


def test_a_bad_executor_setting_is_one_line_before_any_work(tmp_path, capsys):
    assert main(["collect", "--out", str(tmp_path / "ds"), "--episodes", "2", "--address", "auto"]) == 2
    assert capsys.readouterr().err.strip() == (
        "dcbf collect: error: address 'auto' is for the ray executor; add --executor ray or drop the address"
    )
    assert main(["benchmark", "--methods", "do_nothing", "--out", str(tmp_path / "b"), "--executor", "dask"]) == 2
    assert "invalid choice: 'dask'" in capsys.readouterr().err
    assert not (tmp_path / "ds").exists() and not (tmp_path / "b").exists()
