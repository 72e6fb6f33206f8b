"""Every shipped card is generated from the record inside its weights: regenerating it changes nothing."""

import pytest
from safetensors import safe_open

from dcbf_zoo.files import file_sha256
from dcbf_zoo.zoo.load import default_cards_dir, read_record
from dcbf_zoo.zoo.record import CARD, WEIGHTS, _table

SHIPPED = sorted(p for p in default_cards_dir().glob("*") if (p / WEIGHTS).is_file())


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: p.name)
def test_the_card_and_the_metadata_come_from_the_record(folder):
    record = read_record(folder)
    assert record.card(file_sha256(folder / WEIGHTS)) == (folder / CARD).read_text()
    with safe_open(str(folder / WEIGHTS), framework="pt") as handle:
        assert handle.metadata() == record.metadata()
    assert record.filter_config.margin == record.filter_defaults.get("margin", 0.0)  # older cards left it out


def test_the_zoo_ships_barriers():
    assert len(SHIPPED) >= 6


def test_card_tables_put_numbered_columns_in_numeric_order():
    rows = [{"margin": 0.0, "safe & reach @10": "1/3", "safe & reach @20": "2/3", "safe & reach @4": "3/3", "safe & reach @40": "0/3", "total": 6}]
    header = _table(rows)[0]
    assert header == "| margin | safe & reach @4 | safe & reach @10 | safe & reach @20 | safe & reach @40 | total |"
    assert _table(rows)[2] == "| 0.0 | 3/3 | 1/3 | 2/3 | 0/3 | 6 |"
    calibrated = [p for p in SHIPPED if "safe & reach @" in (p / CARD).read_text()]
    assert calibrated and all("| margin | safe & reach @4 | safe & reach @10 |" in (p / CARD).read_text() for p in calibrated)
