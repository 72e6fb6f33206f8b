"""Every shipped result records the MuJoCo, torch and NumPy it was made with; set-up pins those; a
run on another stack is told so."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zarr

from pinned import ROOT, pinned_versions

import dcbf_zoo
from dcbf_zoo._version import describe, differences, public, stack_versions
from dcbf_zoo.evaluation import benchmark as bench

RESULT_FOLDERS = sorted(p.parent for p in (ROOT / "docs").rglob("results.jsonl"))
CARDS = sorted(p.parent for p in (ROOT / "cards").glob("*/model.safetensors"))


def same_release(a: dict, b: dict) -> bool:
    return not differences(a, b) and set(a) == set(b)


def test_setup_pins_every_version_a_result_depends_on():
    assert set(pinned_versions()) == {"mujoco", "torch", "numpy"}
    makefile = (ROOT / "Makefile").read_text()
    assert "-c $(CONSTRAINTS)" in makefile and "CONSTRAINTS ?= constraints.txt" in makefile


@pytest.mark.parametrize("folder", RESULT_FOLDERS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_committed_benchmark_records_the_pinned_versions(folder):
    recorded = bench.recorded_versions(folder)
    assert recorded is not None and same_release(recorded, pinned_versions()), recorded
    assert f"Made with {describe(recorded)}." in (folder / "results.md").read_text()


def test_the_committed_suite_records_the_pinned_versions():
    suite = ROOT / "docs" / "rates" / "generalisation"
    assert same_release(json.loads((suite / "versions.json").read_text()), pinned_versions())
    recorded = json.loads((suite / "versions.json").read_text())
    assert f"Made with {describe(recorded)}." in (suite / "suite.md").read_text()


@pytest.mark.parametrize("card", CARDS, ids=lambda p: p.name)
def test_every_card_records_the_versions_that_trained_and_measured_it(card):
    record = dcbf_zoo.load_barrier(str(card)).record
    assert same_release(record.versions, pinned_versions())
    if record.benchmark:
        assert same_release(record.benchmark_versions, pinned_versions())
        assert f"Measured with {describe(record.benchmark_versions)}." in (card / "README.md").read_text()


@pytest.mark.parametrize("name", ["bottles-4", "mixed-6-sample"])
def test_every_shipped_part_records_its_simulator(name):
    root = ROOT / "datasets" / name
    for entry in json.loads((root / "manifest.json").read_text())["parts"]:
        attrs = zarr.open_group(str(root / entry["path"]), mode="r").attrs
        assert entry["versions"]["mujoco"] == attrs["mujoco_version"] == pinned_versions()["mujoco"]


def test_a_new_part_records_mujoco_torch_and_numpy(dataset):
    entry = json.loads((dataset / "manifest.json").read_text())["parts"][0]
    attrs = zarr.open_group(str(dataset / entry["path"]), mode="r").attrs
    assert entry["versions"] == attrs["versions"] == stack_versions()
    assert f"mujoco: {stack_versions()['mujoco']}" in (dataset / "README.md").read_text()


def test_differences_name_the_package_and_both_versions():
    here = {"mujoco": "4.1.0", "torch": "2.13.0+cpu", "numpy": "2.4.6"}
    assert differences({"mujoco": "4.0.1", "torch": "2.13.0", "numpy": "2.4.6"}, here) == ["mujoco 4.0.1 there, 4.1.0 here"]
    assert differences(None, here) == [] and differences({"mujoco": "4.1.0"}, here) == []
    assert public("2.13.0+cpu") == "2.13.0"


def _shipped_elsewhere(tmp_path: Path, mujoco: str) -> Path:
    """A folder laid out as a checkout whose committed benchmark another MuJoCo made."""
    shipped = tmp_path / "checkout" / bench.SHIPPED_RESULTS
    shipped.mkdir(parents=True)
    (shipped / "versions.json").write_text(json.dumps({**stack_versions(), "mujoco": mujoco}))
    return tmp_path / "checkout"


def test_dcbf_benchmark_says_when_the_shipped_results_were_made_with_another_mujoco(tmp_path):
    checkout = _shipped_elsewhere(tmp_path, "3.9.0")
    args = ["--objects", "4", "--episodes", "1", "--methods", "do_nothing", "--out", str(tmp_path / "run"), "--quiet", "--workers", "1"]
    done = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", "benchmark", *args], cwd=checkout, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"note: the shipped results in docs/rates/paper were made with other versions (mujoco 3.9.0 there, {stack_versions()['mujoco']} here)" in done.stdout
    assert json.loads((tmp_path / "run" / "versions.json").read_text()) == stack_versions()
    # and a pinned checkout's run says nothing of it
    (checkout / bench.SHIPPED_RESULTS / "versions.json").write_text(json.dumps(stack_versions()))
    again = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", "benchmark", *args], cwd=checkout, capture_output=True, text=True)
    assert again.returncode == 0 and "note:" not in again.stdout


def test_a_run_folder_another_stack_began_is_not_mixed_with_this_ones(tmp_path):
    config = bench.BenchmarkConfig(methods=("do_nothing",), counts=(4,), episodes=1)
    bench.run_benchmark(config, tmp_path, workers=1, progress=False)
    (tmp_path / "versions.json").write_text(json.dumps({**stack_versions(), "mujoco": "3.9.0"}))
    with pytest.raises(bench.VersionMismatch, match=r"made with MuJoCo 3\.9\.0.*give a new --out"):
        bench.run_benchmark(config, tmp_path, workers=1, progress=False)
