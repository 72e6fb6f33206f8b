"""`dcbf refine` asked again is the same round: without --version too, and after a kill once it
had committed. Nothing is written twice, and the command says so."""

import os
import subprocess
import sys

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.format import STAGING_DIR
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.files import CRASH_ENV

ROUND = ["--barrier", "bottles4-initial", "--band", "0.5", "--steps", "2", "--samples", "3", "--seed", "1", "--workers", "1", "--quiet"]


def refine_argv(dataset, *extra):
    return ["refine", "--dataset", str(dataset), *ROUND, *extra]


def test_rerunning_a_round_without_a_version_writes_nothing_and_says_so(dataset, capsys):
    assert main(refine_argv(dataset)) == 0
    assert "wrote delta r001" in capsys.readouterr().out
    assert main(refine_argv(dataset)) == 0
    out = capsys.readouterr().out
    assert "already committed as part r001" in out and "nothing written" in out and "--version r001" in out
    assert open_dataset(dataset).versions == ["base", "r001"]
    # a second round on purpose names the version it refines
    assert main(refine_argv(dataset, "--version", "r001")) == 0
    assert open_dataset(dataset).versions == ["base", "r001", "r002"]


def test_a_round_killed_after_writing_the_card_is_not_committed_twice(dataset):
    env = {**os.environ, CRASH_ENV: "card-written"}
    argv = [sys.executable, "-m", "dcbf_zoo.cli", *refine_argv(dataset)]
    killed = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert killed.returncode == 75, killed.stderr[-2000:]
    assert open_dataset(dataset).versions == ["base", "r001"]

    env.pop(CRASH_ENV)
    rerun = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "nothing written" in rerun.stdout
    assert open_dataset(dataset).versions == ["base", "r001"]
    assert validate_dataset(dataset) == []
    assert not list((dataset / STAGING_DIR).glob("*/resim_*.npz"))
