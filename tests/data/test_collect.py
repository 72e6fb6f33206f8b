import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dcbf_zoo.data import DatasetError, open_dataset
from dcbf_zoo.data.collect import collect, collection_run, episode_seed
from dcbf_zoo.data.store import staging_folder
from dcbf_zoo.data.format import STAGING_DIR
from dcbf_zoo.data.validate import validate_dataset

from factories import interrupt_after, tiny_request

CLI = [sys.executable, "-m", "dcbf_zoo.cli"]
ARGS = ["--objects", "3", "--area", "0.4", "0.4", "--policy", "backstep", "--seed", "5", "--quiet"]


def test_workers_do_not_change_the_data(tmp_path):
    one = collect(tmp_path / "one", tiny_request(episodes=4, seed=2), workers=1, progress=False)
    two = collect(tmp_path / "two", tiny_request(episodes=4, seed=2), workers=2, progress=False)
    assert one["counts"] == two["counts"]
    a, b = open_dataset(tmp_path / "one").part("base"), open_dataset(tmp_path / "two").part("base")
    for name in ("steps/objects", "steps/sim_state", "episodes/seed", "episodes/mass"):
        np.testing.assert_array_equal(a.read(name), b.read(name))
    assert a.read("episodes/seed").tolist() == [episode_seed(2, k) for k in range(4)]


def test_killed_collection_leaves_the_last_version_and_resumes_without_loss_or_duplicates(dataset):
    before = open_dataset(dataset)
    checksum = before.checksum
    episodes = 24
    proc = subprocess.Popen(CLI + ["collect", "--out", str(dataset), "--episodes", str(episodes)] + ARGS)
    staging = dataset / STAGING_DIR  # one folder per run, named by it
    deadline = time.time() + 60
    while len(list(staging.glob("*/episode_*.npz"))) < 3 and time.time() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    staged = len(list(staging.glob("*/episode_*.npz")))
    assert 3 <= staged < episodes, "the run finished before it could be killed; make it longer"

    after = open_dataset(dataset)  # readable at its last complete version
    assert after.versions == ["base"] and after.checksum == checksum
    assert validate_dataset(dataset) == []

    refused = subprocess.run(CLI + ["collect", "--out", str(dataset), "--episodes", str(episodes)] + ARGS, capture_output=True, text=True)
    assert refused.returncode == 2 and "rerun with --resume" in refused.stderr
    result = subprocess.run(
        CLI + ["collect", "--out", str(dataset), "--episodes", str(episodes), "--resume"] + ARGS, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    part = open_dataset(dataset).part("r001")
    assert part.read("episodes/seed").tolist() == [episode_seed(5, k) for k in range(episodes)]
    assert not list(staging.glob("*/episode_*.npz"))
    assert validate_dataset(dataset) == []


def test_resume_with_other_settings_is_refused(dataset):
    staging = staging_folder(dataset, collection_run(tiny_request(episodes=6, seed=1)))

    with pytest.raises(KeyboardInterrupt):
        collect(dataset, tiny_request(episodes=6, seed=1), progress=False, on_episode=interrupt_after(2))
    assert len(list(staging.glob("episode_*.npz"))) == 2
    with pytest.raises(DatasetError, match=r"had other settings \(episodes, seed\)"):
        collect(dataset, tiny_request(episodes=8, seed=2), resume=True, progress=False)
    entry = collect(dataset, tiny_request(episodes=6, seed=1), resume=True, progress=False)
    assert entry["counts"]["episodes"] == 6


def test_collect_command_records_how_to_regenerate(tmp_path, capsys):
    from dcbf_zoo.cli import main
    from dcbf_zoo.data.card import read_card_fields

    out = tmp_path / "bottles"
    assert main(["collect", "--out", str(out), "--episodes", "2", "--objects", "3", "--area", "0.4", "0.4", "--quiet"]) == 0
    assert "wrote part base (base): 2 episodes" in capsys.readouterr().out
    fields = read_card_fields(out)
    assert fields["regenerate"] == (
        f"dcbf collect --out {out}-paper --objects 3 --area 0.4 0.4 --episodes 1200 --policy backstep --workers 1 --seed 0"
    )
    assert "Made with:" in (out / "README.md").read_text()
    assert validate_dataset(out) == []
