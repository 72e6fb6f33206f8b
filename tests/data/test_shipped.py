"""The dataset shipped in the repository is valid and says what it is."""

from pathlib import Path

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.card import read_card_fields
from dcbf_zoo.data.validate import validate_dataset

SHIPPED = Path(__file__).resolve().parents[2] / "datasets" / "bottles-4"


def test_bottles4_is_valid_and_its_card_gives_counts_balance_and_how_to_regenerate():
    assert validate_dataset(SHIPPED) == []
    fields = read_card_fields(SHIPPED)
    version = open_dataset(SHIPPED)
    assert fields["counts"] == version.counts()
    assert fields["object_counts"] == [4] and fields["collection_policy"] == "backstep"
    assert "--episodes 1200" in fields["regenerate"]
    assert 0.05 < fields["counts"]["unsafe"] / fields["counts"]["transitions"] < 0.5
    size = sum(p.stat().st_size for p in SHIPPED.rglob("*") if p.is_file())
    assert size <= 30 * 2**20
