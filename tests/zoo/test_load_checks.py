"""Loading refuses, with a BarrierLoadError that says why, whatever it cannot read or trust."""

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import yaml
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from dcbf_zoo.files import file_sha256
from dcbf_zoo.zoo import BarrierLoadError, list_barriers, load_barrier
from dcbf_zoo.zoo.load import check_zoo, default_cards_dir
from dcbf_zoo.zoo.publish import write_published
from dcbf_zoo.zoo.record import METADATA_KEY


def rewrite_card(folder, edit):
    """Edit the card's front matter in place, keeping its body."""
    text = (folder / "README.md").read_text()
    front, body = text[4:].split("\n---", 1)
    fields = yaml.safe_load(front)
    edit(fields)
    (folder / "README.md").write_text("---\n" + yaml.safe_dump(fields, sort_keys=False) + "---" + body)


def reseal(folder, tensors=None, metadata=None):
    """Rewrite the weights (tensors and/or metadata changed) and give the card their new checksum,
    so only the change itself is left to refuse."""
    path = folder / "model.safetensors"
    with safe_open(str(path), framework="pt") as handle:
        meta = handle.metadata()
    save_file(tensors if tensors is not None else load_file(str(path)), str(path), metadata=metadata or meta)
    rewrite_card(folder, lambda f: f["dcbf"].update(weights_sha256=file_sha256(path)))


# -- what a reference names ------------------------------------------------------------


def test_a_folder_in_the_working_directory_does_not_shadow_the_zoo(tmp_path, monkeypatch):
    shutil.copytree(default_cards_dir() / "bottles4-hold10-initial", tmp_path / "bottles4-initial")
    monkeypatch.chdir(tmp_path)
    assert load_barrier("bottles4-initial").record.name == "bottles4-initial"  # the zoo's
    assert load_barrier("./bottles4-initial").record.name == "bottles4-hold10-initial"  # the folder, asked for as a path
    assert load_barrier(Path("bottles4-initial")).record.name == "bottles4-hold10-initial"


@pytest.mark.parametrize(
    "reference",
    ["bottles4-hold10-refined-s0.01/../bottles4-initial", "../cards/bottles4-initial", Path("cards/../cards/bottles4-initial")],
)
def test_a_reference_through_dot_dot_is_refused_by_name(reference):
    with pytest.raises(BarrierLoadError, match=r"contains '\.\.'") as refused:
        load_barrier(reference)
    assert str(reference) in str(refused.value)


@pytest.mark.parametrize("reference", ["Bottles4-Initial", "bottles4 initial", "x", 42])
def test_a_reference_that_is_neither_a_zoo_name_nor_a_path_is_refused(reference):
    with pytest.raises(BarrierLoadError, match="is not a zoo name|expected a zoo name or a folder path"):
        load_barrier(reference)


# -- the card and the record agree ------------------------------------------------------


@pytest.mark.parametrize(
    "edit, field, card_says, weights_say",
    [
        (lambda d: d["filter_defaults"].update(margin=0.5), "filter_defaults", "margin=0.5", "margin=0.0"),
        (lambda d: d["filter_defaults"].update(radius=0.6), "filter_defaults", "radius=0.6", "radius=0.3"),
        (lambda d: d["filter_defaults"].update(threads=4), "filter_defaults", "threads=4", "threads=1"),
        (lambda d: d["dataset"].update(version="r001"), "dataset", "version='r001'", "version='base'"),
        (lambda d: d.update(parameters=7), "parameters", "7", None),
        (lambda d: d["config"].update(lstm_hidden=32), "config", "lstm_hidden=32", "lstm_hidden=8"),
    ],
    ids=["margin", "radius", "threads", "dataset", "parameters", "config"],
)
def test_a_card_that_disagrees_with_the_weights_record_is_refused_naming_both_values(published, edit, field, card_says, weights_say):
    folder, _ = published
    rewrite_card(folder, lambda f: edit(f["dcbf"]))
    with pytest.raises(BarrierLoadError, match=f"the card's {field} .* disagrees with the weights'") as refused:
        load_barrier(folder)
    assert card_says in str(refused.value) and (weights_say or "") in str(refused.value)


def test_a_card_that_leaves_out_a_filter_default_agrees_when_the_record_holds_the_default(published):
    folder, _ = published
    rewrite_card(folder, lambda f: f["dcbf"]["filter_defaults"].pop("threads"))  # as cards written before the field
    assert load_barrier(folder).record.deployment.threads == 1


# -- every failure is a BarrierLoadError -------------------------------------------------


def broken_yaml(folder):
    (folder / "README.md").write_text("---\ndcbf: {config: [1, 2\n---\n# body\n")


def not_a_mapping(folder):
    (folder / "README.md").write_text("---\n- just\n- a list\n---\n# body\n")


def dcbf_not_a_mapping(folder):
    rewrite_card(folder, lambda f: f.update(dcbf="text"))


def no_card(folder):
    (folder / "README.md").unlink()


def no_weights(folder):
    (folder / "model.safetensors").unlink()


def unreadable_weights(folder):
    (folder / "model.safetensors").write_bytes(b"not a safetensors file at all")
    rewrite_card(folder, lambda f: f["dcbf"].update(weights_sha256=file_sha256(folder / "model.safetensors")))


def broken_record_json(folder):
    with safe_open(str(folder / "model.safetensors"), framework="pt") as handle:
        meta = handle.metadata()
    reseal(folder, metadata={**meta, METADATA_KEY: meta[METADATA_KEY][:-20]})


def record_with_an_unknown_field(folder):
    with safe_open(str(folder / "model.safetensors"), framework="pt") as handle:
        meta = handle.metadata()
    record = json.loads(meta[METADATA_KEY])
    reseal(folder, metadata={**meta, METADATA_KEY: json.dumps({**record, "colour": "red"})})


def filter_defaults_not_a_mapping(folder):
    rewrite_card(folder, lambda f: f["dcbf"].update(filter_defaults=[0.3]))


@pytest.mark.parametrize(
    "damage, reason",
    [
        (broken_yaml, "its front matter: not valid YAML"),
        (not_a_mapping, "front matter is a list; expected a mapping"),
        (dcbf_not_a_mapping, "'dcbf' is str; expected a mapping"),
        (no_card, "README.md is missing"),
        (no_weights, "model.safetensors is missing"),
        (unreadable_weights, "not a readable safetensors file"),
        (broken_record_json, f"its {METADATA_KEY} cannot be read"),
        (record_with_an_unknown_field, r"unknown fields \['colour'\]"),
        (filter_defaults_not_a_mapping, "the card's filter_defaults is a list; expected a mapping"),
    ],
    ids=lambda v: v.__name__ if callable(v) else "",
)
def test_a_damaged_folder_is_refused_with_a_barrier_load_error(published, damage, reason):
    folder, _ = published
    damage(folder)
    with pytest.raises(BarrierLoadError, match=reason):
        load_barrier(folder)


def test_weights_whose_shapes_disagree_with_the_config_are_refused(published):
    folder, _ = published
    tensors = load_file(str(folder / "model.safetensors"))
    tensors["head.0.weight"] = torch.zeros(3, 3)
    reseal(folder, tensors=tensors)
    with pytest.raises(BarrierLoadError, match=r"head.0.weight is \(3, 3\), expected"):
        load_barrier(folder)


# -- the zoo's listing verifies each entry -----------------------------------------------


def test_check_zoo_lists_what_loads_and_says_what_does_not(published):
    folder, _ = published
    cards = folder.parent
    barrier = load_barrier(folder)
    write_published(barrier, replace(barrier.record, name="test-other", filter_defaults={**barrier.record.filter_defaults, "margin": 0.05}), cards / "test-other")
    shutil.copytree(folder, cards / "test-copy")  # holds the record of test-tiny
    records, problems = check_zoo(cards)
    assert [r.name for r in records] == ["test-other", "test-tiny"]
    assert list(problems) == ["test-copy"] and "holds the barrier 'test-tiny'; expected 'test-copy'" in problems["test-copy"]

    # swapped weights: each folder's checksum disagrees with its card (before, each listed under the other's name)
    a, b = cards / "test-tiny" / "model.safetensors", cards / "test-other" / "model.safetensors"
    a_bytes = a.read_bytes()
    a.write_bytes(b.read_bytes())
    b.write_bytes(a_bytes)
    records, problems = check_zoo(cards)
    assert records == [] and sorted(problems) == ["test-copy", "test-other", "test-tiny"]
    assert "disagrees with the card's" in problems["test-tiny"] and "disagrees with the card's" in problems["test-other"]
    assert list_barriers(cards) == []
    with pytest.raises(BarrierLoadError, match="holds the barrier 'test-tiny'; expected 'test-copy'"):
        load_barrier("test-copy", cards_dir=cards)


def test_the_shipped_zoo_verifies():
    records, problems = check_zoo()
    assert problems == {} and len(records) >= 6
