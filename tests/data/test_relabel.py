import math

import numpy as np
import pytest

from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.data.relabel import HoldLabelConfig, current_labels, relabel
from dcbf_zoo.rollout import hold_peaks
from dcbf_zoo.data.store import read_manifest
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.sim import ClutterWorld

THRESHOLD = math.radians(15.0)


def by_hand(part, step: int, obj: int, hold: int) -> int:
    """The hold label of sample (step, obj), simulated here step by step."""
    world = ClutterWorld(part.scene_spec(part.episode_of_row(step)), part.scene_config)
    world.set_state(part.sim_state(step + 1))
    peak = world.tilts()[obj]
    for _ in range(hold):
        world.step(np.zeros(2))
        peak = max(peak, world.tilts()[obj])
    return int(peak >= THRESHOLD)


def test_a_falling_bottle_is_unsafe_by_the_hold_rule_before_it_reaches_15_degrees(dataset):
    part = open_dataset(dataset).part("base")
    tilt = part.read("steps/objects")[:, :, 3]
    # the first step of a recorded fall, some steps before 15 deg, whose object still goes past it
    crossings = np.argwhere((tilt[1:] >= THRESHOLD) & (tilt[:-1] < THRESHOLD))
    assert len(crossings), "the tiny dataset should hold a fall"
    row, obj = (int(v) for v in crossings[0])
    world = ClutterWorld(part.scene_spec(part.episode_of_row(row)), part.scene_config)
    peaks = hold_peaks(world, part.read("steps/sim_state")[row - 1 : row + 1], hold=10)
    assert tilt[row, obj] < THRESHOLD  # one-step safe at this step ...
    assert peaks[-1, obj] >= THRESHOLD  # ... but standing still from here it still falls


def test_relabel_writes_only_the_changed_labels_and_they_match_a_hand_simulation(dataset):
    before = build_transitions(open_dataset(dataset), TransitionConfig(free_space_keep=1.0))
    entry = relabel(dataset, HoldLabelConfig(hold=6), progress=False, command="dcbf relabel --hold 6")
    assert entry["kind"] == "labels" and entry["id"] == "r001"
    assert entry["producer"]["rule"] == "hold" and entry["producer"]["settings"] == {"hold": 6}
    assert validate_dataset(dataset) == []
    version = open_dataset(dataset)
    overrides = version.overrides()
    assert len(overrides["label"]) == entry["counts"]["overrides"] > 0
    # looking further ahead can only add unsafe samples to one-step truth
    assert np.all(overrides["label"] == 1)
    part = version.part("base")
    for k in range(0, len(overrides["label"]), max(1, len(overrides["label"]) // 5)):
        assert by_hand(part, int(overrides["step"][k]), int(overrides["object"][k]), 6) == 1
    # and a sample it left alone has the same label by hand
    grid = current_labels(version)[0]
    safe_rows = np.argwhere(grid[:-1] == 0)
    step, obj = (int(v) for v in safe_rows[len(safe_rows) // 2])
    assert by_hand(part, step, obj, 6) == 0
    after = build_transitions(version, TransitionConfig(free_space_keep=1.0))
    assert after.balance["unsafe"] == before.balance["unsafe"] + len(overrides["label"])
    # the version before the delta reads its own labels
    assert build_transitions(open_dataset(dataset, "base"), TransitionConfig(free_space_keep=1.0)).balance == before.balance


def test_the_delta_does_not_depend_on_the_order_episodes_finish_in(dataset, tmp_path, monkeypatch):
    """Workers (local or Ray) finish episodes in any order: the overrides come out sorted by key."""
    import shutil

    from dcbf_zoo.data import relabel as module

    twin = tmp_path / "twin"
    shutil.copytree(dataset, twin)
    relabel(dataset, HoldLabelConfig(hold=6), progress=False)
    in_order = module.run_jobs
    monkeypatch.setattr(module, "run_jobs", lambda *a, **k: reversed(list(in_order(*a, **k))))
    relabel(twin, HoldLabelConfig(hold=6), progress=False)
    for name in ("part", "step", "object", "label"):
        a, b = open_dataset(dataset).overrides()[name], open_dataset(twin).overrides()[name]
        np.testing.assert_array_equal(a, b)
    keys = open_dataset(dataset).overrides()
    assert np.all(np.diff(keys["step"]) >= 0) and len(keys["step"]) > 1


def test_relabelling_again_with_the_same_rule_writes_nothing(dataset):
    relabel(dataset, HoldLabelConfig(hold=6), progress=False)
    parts = len(read_manifest(dataset)["parts"])
    again = relabel(dataset, HoldLabelConfig(hold=6), progress=False)  # its own delta: recognised, not recomputed
    assert again["already_committed"] and again["id"] == "r001"
    assert len(read_manifest(dataset)["parts"]) == parts


def test_only_the_newest_version_can_be_relabelled_and_a_refused_call_changes_nothing(dataset):
    relabel(dataset, HoldLabelConfig(hold=6), progress=False)
    manifest = (dataset / "manifest.json").read_text()
    with pytest.raises(DatasetError, match="only the newest version"):
        relabel(dataset, HoldLabelConfig(hold=8), version="base", progress=False)
    assert (dataset / "manifest.json").read_text() == manifest
    assert validate_dataset(dataset) == []


@pytest.mark.parametrize("hold", [0, -3, 2.5, 1000])
def test_a_bad_hold_names_the_field(hold):
    with pytest.raises(ValueError, match="hold="):
        HoldLabelConfig(hold=hold)


def test_the_relabel_command_reports_the_delta_and_then_that_nothing_changed(dataset, capsys):
    from dcbf_zoo.cli import main

    assert main(["relabel", "--dataset", str(dataset), "--hold", "6", "--quiet"]) == 0
    assert "wrote labels delta r001" in capsys.readouterr().out
    assert read_manifest(dataset)["parts"][-1]["producer"]["command"].startswith("dcbf relabel")
    assert main(["relabel", "--dataset", str(dataset), "--hold", "6", "--quiet"]) == 0
    assert "nothing written" in capsys.readouterr().out
