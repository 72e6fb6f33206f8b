"""Where names are found: an explicit folder, then $DCBF_ZOO_CARDS, the user's own zoo (where
publish writes), the shipped zoo; datasets by name the same way."""

import importlib
import shutil

import pytest

import dcbf_zoo
from dcbf_zoo.cli import main
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.places import shipped_dir, user_dir
from dcbf_zoo.zoo.load import BarrierLoadError, default_cards_dir, load_barrier, resolve, user_cards_dir, zoo_search_path
from dcbf_zoo.zoo.publish import publish, rewrite_record

NAME = "bottles4-initial"


@pytest.fixture
def own_zoo(tmp_path, monkeypatch):
    """A fresh user folder for this test, empty."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    return user_cards_dir()


def test_a_name_comes_from_the_first_folder_that_holds_it(own_zoo, tmp_path, monkeypatch):
    assert resolve(NAME) == default_cards_dir() / NAME  # only the shipped zoo holds it
    shutil.copytree(default_cards_dir() / NAME, own_zoo / NAME)
    assert resolve(NAME) == own_zoo / NAME and load_barrier(NAME).record.name == NAME  # the user's zoo first
    team = tmp_path / "team"
    shutil.copytree(default_cards_dir() / NAME, team / NAME)
    monkeypatch.setenv("DCBF_ZOO_CARDS", str(team))
    assert zoo_search_path() == [team, own_zoo, default_cards_dir()]
    assert resolve(NAME) == team / NAME  # then $DCBF_ZOO_CARDS before both
    assert resolve("bottles4-hold10-initial") == default_cards_dir() / "bottles4-hold10-initial"  # the rest still shipped
    assert resolve(NAME, cards_dir=own_zoo) == own_zoo / NAME  # an explicit folder is the only one
    with pytest.raises(BarrierLoadError, match=r"not one of \['bottles4-initial'\] in " + str(own_zoo)):
        resolve("bottles4-hold10-initial", cards_dir=own_zoo)
    assert resolve(str(team / NAME)) == team / NAME  # a path is a path


def test_zoo_list_shows_every_folder_and_which_one_each_barrier_came_from(own_zoo, capsys):
    shutil.copytree(default_cards_dir() / NAME, own_zoo / NAME)
    assert main(["zoo"]) == 0
    out = capsys.readouterr().out
    assert f"| {NAME} | bottles-4@base |" in out and out.split(f"| {NAME} |")[1].split("\n")[0].endswith("| 1 |")
    assert "| bottles4-hold10-refined-s0.01 |" in out and f"1 = {own_zoo}; 2 = {default_cards_dir()}" in out


def test_publish_writes_into_the_users_zoo_by_default_and_the_name_loads_at_once(own_zoo, trained):
    checkpoint, _ = trained
    folder = publish(checkpoint, "test-own", command="python recipes/train.py fit --config x.yaml")
    assert folder == own_zoo / "test-own" and (folder / "model.safetensors").is_file()
    assert dcbf_zoo.load_barrier("test-own").record.name == "test-own"


def test_a_change_to_an_installed_wheels_card_goes_into_the_users_zoo(own_zoo, tmp_path, monkeypatch):
    wheel = tmp_path / "site-packages" / "dcbf_zoo" / "_shipped"
    shutil.copytree(default_cards_dir() / NAME, wheel / "cards" / NAME)
    monkeypatch.setenv("DCBF_ZOO_CARDS", str(wheel / "cards"))
    monkeypatch.setattr(importlib.import_module("dcbf_zoo.zoo.publish"), "SHIPPED", wheel)
    before = (wheel / "cards" / NAME / "README.md").read_text()
    folder = rewrite_record(NAME, summary="Calibrated again by its user.")
    assert folder == own_zoo / NAME and "Calibrated again by its user." in (folder / "README.md").read_text()
    assert (wheel / "cards" / NAME / "README.md").read_text() == before


def test_datasets_are_found_by_name_the_same_way(tmp_path, monkeypatch, dataset):
    shipped = dcbf_zoo.open_dataset("bottles-4")
    assert shipped.root == shipped_dir("datasets") / "bottles-4" and shipped.name == "bottles-4"
    monkeypatch.setenv("DCBF_ZOO_DATASETS", str(dataset.parent))
    assert dcbf_zoo.open_dataset(dataset.name).root == dataset  # the variable's folder first
    shutil.copytree(dataset, user_dir("datasets") / "tiny-copy")
    assert dcbf_zoo.open_dataset("tiny-copy").root == user_dir("datasets") / "tiny-copy"  # then the user's folder
    with pytest.raises(DatasetError, match=r"no dataset named 'bottles-5'.*write a folder as a path, e.g. './bottles-5'"):
        dcbf_zoo.open_dataset("bottles-5")
    monkeypatch.chdir(dataset.parent)
    assert dcbf_zoo.open_dataset(f"./{dataset.name}").root.resolve() == dataset.resolve()
