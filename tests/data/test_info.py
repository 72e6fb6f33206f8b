"""`dcbf dataset info` says what made every part: a policy, a relabelling rule, or a barrier by
name (a refinement loop's own checkpoints traced back to the barrier it started from) and checksum."""

import json
from pathlib import Path

from dcbf_zoo.cli import main
from dcbf_zoo.data.info import producer_label

SHIPPED = Path(__file__).resolve().parents[2] / "datasets" / "bottles-4"


def shipped_parts() -> dict:
    return {p["id"]: p for p in json.loads((SHIPPED / "manifest.json").read_text())["parts"]}


def test_every_part_of_the_shipped_dataset_names_what_made_it():
    parts = shipped_parts()
    label = {pid: producer_label(entry, parts) for pid, entry in parts.items()}
    assert label["base"] == "backstep policy, seed 0"
    assert label["r007"] == "relabelled by the 10-step hold rule"
    assert label["r008"] == "bottles4-hold10-initial (sha256:26a8ac7af4a1…)"
    assert label["r010"] == "bottles4-hold10-initial fine-tuned on r008, r009 (sha256:8c46d7982c23…)"
    assert label["r012"].startswith("bottles4-hold10-initial (")  # the second loop starts again from it
    assert not any("None" in text or ".ckpt" in text for text in label.values())


def test_a_checkpoint_whose_source_is_unknown_is_named_as_a_checkpoint():
    parts = shipped_parts()
    orphan = {**parts["r009"], "producer": {**parts["r009"]["producer"], "source_version": "r999"}}
    assert producer_label(orphan, parts).startswith("checkpoint finetuned.ckpt (sha256:")


def test_info_gives_a_labels_delta_the_object_counts_of_its_version(capsys):
    assert main(["dataset", "info", "--dataset", "bottles-4"]) == 0
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| r0")}
    assert rows["r007"][2] == "relabelled by the 10-step hold rule" and rows["r007"][3] == "4"
