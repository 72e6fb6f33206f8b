"""Two counts of one version, each saying what it counts: ground truth before overrides (the card,
`counts()`) and the labels training reads (`labelled_counts()`, `dcbf dataset info`)."""

import re

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset


def test_info_shows_the_labels_training_reads_and_names_the_ground_truth_the_card_counts(capsys):
    version = open_dataset("bottles-4")
    truth, labelled = version.counts(), version.labelled_counts()
    # r007's hold labels turn safe samples unsafe: the two counts differ, by the overrides alone
    assert labelled["unsafe"] > truth["unsafe"] and labelled["safe"] + labelled["unsafe"] == truth["safe"] + truth["unsafe"]
    assert main(["dataset", "info", "--dataset", "bottles-4"]) == 0
    out = capsys.readouterr().out
    newest = next(line for line in out.splitlines() if line.startswith(f"| {version.version} |"))
    assert f"| {labelled['safe']} | {labelled['unsafe']} |" in newest
    said = re.search(r"ground truth before overrides \((\w+):\s+(\d+) safe / (\d+) unsafe", " ".join(out.split()))
    assert said and said.groups() == (version.version, str(truth["safe"]), str(truth["unsafe"]))


def test_a_version_without_overrides_counts_the_same_both_ways():
    base = open_dataset("bottles-4", "base")
    assert base.labelled_counts() == base.counts()
