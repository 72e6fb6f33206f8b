"""Fault injection: a real writer killed at each of its commit points (the `crash_point` hooks).

After each kill the dataset's last version reads and validates, and rerunning the same
command finishes the run without writing anything twice.
"""

import json
import os
import subprocess
import sys

import pytest

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.files import CRASH_ENV

POINTS = ("part-written", "part-renamed", "manifest-written", "card-written")


def dcbf(*args, crash_at=None):
    env = dict(os.environ)
    env.pop(CRASH_ENV, None)
    if crash_at:
        env[CRASH_ENV] = crash_at
    return subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True, env=env, timeout=300)


def collect(root, seed, crash_at=None, *extra):
    return dcbf("collect", "--out", str(root), "--objects", "4", "--area", "0.4", "0.4", "--episodes", "3",
                "--seed", str(seed), "--quiet", *extra, crash_at=crash_at)


def episode_seeds(root):
    version = open_dataset(root)
    return [int(s) for p in version.parts if p.n_steps for s in p.read("episodes/seed")]


@pytest.mark.parametrize("point", POINTS)
def test_a_collection_killed_at_each_commit_point_leaves_a_valid_dataset_and_resumes_once(template_dataset, tmp_path, point):
    root = tmp_path / "ds"
    import shutil

    shutil.copytree(template_dataset, root)
    before = episode_seeds(root)
    killed = collect(root, 7, point)
    assert killed.returncode == 75, killed.stderr[-2000:]

    # the last committed version reads and validates, whatever the moment of the kill
    assert validate_dataset(root) == []
    committed = point in ("manifest-written", "card-written")
    assert open_dataset(root).versions == (["base", "r001"] if committed else ["base"])

    # the same command finishes the run: the delta exists exactly once
    resumed = collect(root, 7, None, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    again = collect(root, 7)
    assert again.returncode == 0, again.stderr[-2000:]
    assert open_dataset(root).versions == ["base", "r001"]
    seeds = episode_seeds(root)
    assert len(seeds) == len(before) + 3 and len(set(seeds)) == len(seeds)
    assert validate_dataset(root) == []
    assert not list((root / ".staging").glob("*/episode_*.npz")) and not list((root / ".tmp").glob("*"))
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["parts"][1]["producer"]["run"].startswith("collect-")


def test_rerunning_a_finished_collection_writes_nothing(dataset):
    from factories import tiny_request

    from dcbf_zoo.data.collect import collect as collect_into

    entry = collect_into(dataset, tiny_request(), progress=False)  # the fixture's own run, again
    assert entry["already_committed"] and entry["id"] == "base"
    assert open_dataset(dataset).versions == ["base"]


def test_a_relabelling_killed_after_its_manifest_update_is_not_written_twice(dataset):
    killed = dcbf("relabel", "--dataset", str(dataset), "--hold", "10", "--quiet", crash_at="manifest-written")
    assert killed.returncode == 75, killed.stderr[-2000:]
    assert validate_dataset(dataset) == []  # the card, one step behind the manifest, is rewritten ...
    rerun = dcbf("relabel", "--dataset", str(dataset), "--hold", "10", "--quiet")
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "already committed as part r001" in rerun.stdout  # recognised, not recomputed
    assert open_dataset(dataset).versions == ["base", "r001"]
    assert validate_dataset(dataset) == []  # ... by the next writer


def test_an_interrupted_collection_survives_another_writers_commit(dataset):
    """Staging is named by the run: a relabelling committed in between does not take its place."""
    from factories import interrupt_after, tiny_request

    from dcbf_zoo.data.collect import collect as collect_into
    from dcbf_zoo.data.relabel import HoldLabelConfig, relabel

    with pytest.raises(KeyboardInterrupt):
        collect_into(dataset, tiny_request(episodes=5, seed=3), progress=False, on_episode=interrupt_after(2))
    assert relabel(dataset, HoldLabelConfig(hold=3), progress=False) is not None  # r001, meanwhile
    staged = list((dataset / ".staging").glob("*/episode_*.npz"))
    assert len(staged) == 2
    ran = []
    entry = collect_into(dataset, tiny_request(episodes=5, seed=3), resume=True, progress=False, on_episode=ran.append)
    assert len(ran) == 3  # the two staged before the relabelling were kept, not collected again
    assert entry["id"] == "r002" and entry["counts"]["episodes"] == 5
    assert validate_dataset(dataset) == []
