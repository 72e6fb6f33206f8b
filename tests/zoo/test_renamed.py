"""A card cites today's paths and commands, though its record, inside the weights, keeps the ones
it was published with: a rename in the repository never rewrites published weights."""

from dataclasses import replace

from safetensors import safe_open

from dcbf_zoo.files import file_sha256
from dcbf_zoo.zoo.load import default_cards_dir, read_record
from dcbf_zoo.zoo.record import METADATA_KEY, WEIGHTS
from dcbf_zoo.zoo.renamed import current

ONESTEP = default_cards_dir() / "bottles4-initial"
"""A shipped barrier whose record cites a folder and a script the repository has since renamed."""


def test_the_record_keeps_its_words_and_the_card_says_todays():
    record = read_record(ONESTEP)
    with safe_open(str(ONESTEP / WEIGHTS), framework="pt") as handle:
        stored = handle.metadata()[METADATA_KEY]
    assert "benchmarks/label_sensitivity.py" in stored and "docs/benchmark-onestep" in stored
    assert record.metadata()[METADATA_KEY] == stored  # read and written back unchanged
    card = record.card(file_sha256(ONESTEP / WEIGHTS))
    assert "label_sensitivity" not in card and "docs/benchmark-onestep" not in card
    assert "`python benchmarks/physics.py labels`" in card and "docs/rates/onestep" in card


def test_each_old_name_becomes_todays():
    old = (
        "docs/benchmark/results.md, docs/benchmark-generalisation/, docs/benchmark-periods/20ms, docs/panda/results.md, "
        "docs/import-example/output.md, (benchmarks/heading_physics.py), "
        "dcbf publish <best ckpt> --name bottles4-mine --margin 0.02"
    )
    assert current(old) == (
        "docs/rates/paper/results.md, docs/rates/generalisation/, docs/rates/periods/20ms, docs/rates/panda/results.md, "
        "docs/examples/import-example/output.md, (`python benchmarks/physics.py headings`), "
        "dcbf publish --checkpoint <best ckpt> --barrier bottles4-mine --margin 0.02"
    )
    assert current(current(old)) == current(old)


def test_todays_names_are_left_as_they_are():
    today = "docs/rates/paper/results.md docs/rates/onestep docs/panda.md docs/panda-still.png `python benchmarks/physics.py labels`"
    assert current(today) == today


def test_a_record_written_today_renders_its_own_words():
    record = replace(read_record(ONESTEP), limitations=["Measured in docs/rates/onestep (`python benchmarks/physics.py labels`)."])
    assert "- Measured in docs/rates/onestep (`python benchmarks/physics.py labels`)." in record.card("0" * 64)
