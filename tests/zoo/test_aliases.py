"""Zoo aliases: a short name (`recommended`) resolves to the card that claims it, and the loaded
barrier's record names the real card."""

import shutil
import subprocess
import sys

import pytest

from dcbf_zoo.zoo.load import BarrierLoadError, alias_entries, default_cards_dir, load_barrier
from dcbf_zoo.zoo.publish import rewrite_record


@pytest.fixture
def zoo(tmp_path):
    for name in ("bottles4-initial", "bottles4-refined-s0.01"):
        shutil.copytree(default_cards_dir() / name, tmp_path / name)
    return tmp_path


def test_an_alias_loads_the_card_that_claims_it_and_the_record_keeps_the_real_name(zoo):
    rewrite_record("bottles4-initial", zoo, aliases=["recommended"])
    barrier = load_barrier("recommended", zoo)
    assert barrier.record.name == "bottles4-initial"
    assert "`recommended`" in (zoo / "bottles4-initial" / "README.md").read_text()  # the card says so
    assert load_barrier("bottles4-initial", zoo).record.aliases == ["recommended"]


def test_two_cards_of_one_zoo_claiming_one_alias_are_refused(zoo):
    rewrite_record("bottles4-initial", zoo, aliases=["recommended"])
    rewrite_record("bottles4-refined-s0.01", zoo, aliases=["recommended"])
    with pytest.raises(BarrierLoadError, match="both 'bottles4-initial' and 'bottles4-refined-s0.01' claim the alias 'recommended'"):
        load_barrier("recommended", zoo)


def test_an_alias_nobody_claims_is_not_a_barrier(zoo):
    assert alias_entries(zoo) == {}
    with pytest.raises(BarrierLoadError, match="no published barrier 'recommended'"):
        load_barrier("recommended", zoo)


def test_the_shipped_zoo_recommends_one_general_barrier():
    claims = alias_entries(default_cards_dir())
    assert set(claims) == {"recommended"}
    assert load_barrier("recommended").record.name == claims["recommended"].name


def test_zoo_list_marks_the_recommended_barrier(zoo):
    rewrite_record("bottles4-initial", zoo, aliases=["recommended"])
    out = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", "zoo", "--cards-dir", str(zoo)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "| bottles4-initial (**recommended**) |" in out.stdout
