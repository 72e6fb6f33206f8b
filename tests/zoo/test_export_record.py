"""`dcbf export-onnx --barrier NAME --out DIR --record`: a checked export listed in the barrier's card, one
entry per folder, read back with the record; refused, with the card as it was, where it may not go."""

import json
import shlex
import subprocess

import pytest

pytest.importorskip("onnx", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')
pytest.importorskip("onnxruntime", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')

from dcbf_zoo import load_barrier  # noqa: E402
from dcbf_zoo.barriers.modeling_onnx import FILES  # noqa: E402
from dcbf_zoo.barriers.onnx_graphs import OPSET  # noqa: E402
from dcbf_zoo.cli import main  # noqa: E402
from dcbf_zoo.files import file_sha256  # noqa: E402
from dcbf_zoo.zoo import export_onnx as exporting  # noqa: E402
from dcbf_zoo.zoo.load import card_block, default_cards_dir, user_cards_dir  # noqa: E402
from dcbf_zoo.zoo.publish import publish  # noqa: E402
from dcbf_zoo.zoo.record import CARD, WEIGHTS  # noqa: E402

SAMPLES = 32
"""Recorded windows checked per export, each at 17 robot positions: enough to run every graph."""


@pytest.fixture
def own_zoo(tmp_path, monkeypatch):
    """An empty user's zoo of this test's own."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    return user_cards_dir()


@pytest.fixture
def mine(trained, own_zoo):
    """The tiny barrier, published into the user's own zoo."""
    return publish(trained[0], "test-tiny", command="python recipes/train.py fit --config x.yaml")


def export(reference, out, dataset, *options) -> int:
    return main(["export-onnx", "--barrier", str(reference), "--out", str(out), "--dataset", str(dataset), "--samples", str(SAMPLES), *options])


def on_disk(out) -> dict:
    return {p.name: {"sha256": file_sha256(p), "bytes": p.stat().st_size} for p in out.iterdir()}


def contents(folder) -> dict:
    return {name: (folder / name).read_bytes() for name in (CARD, WEIGHTS)}


def test_a_recorded_export_is_in_the_card_and_comes_back_with_the_record(mine, template_dataset, capsys):
    out = mine / "onnx"  # inside the card's folder: the graphs travel with it
    assert export("test-tiny", out, template_dataset, "--record") == 0
    assert f"recorded the export in {mine / CARD}" in capsys.readouterr().out
    record = load_barrier("test-tiny").record  # the rewritten pair loads: checksum and card agree
    (entry,) = record.exports
    assert entry["format"] == "onnx" and entry["folder"] == "onnx" and entry["opset"] == OPSET
    assert sorted(entry["files"]) == sorted([*FILES.values(), "RUNTIME.md", "weights.safetensors", "export.json"]) and entry["files"] == on_disk(out)
    assert entry["weights_sha256"] == json.loads((out / "export.json").read_text())["weights_sha256"]
    assert entry["weights_sha256"] == exporting.exported_metadata(out / "barrier.onnx")["weights_sha256"]
    assert 0 < entry["check"]["max_abs_delta_b"] <= exporting.TOLERANCE and entry["check"]["values_compared"] == SAMPLES * 17
    assert sorted(entry["versions"]) == ["dcbf_zoo", "onnx", "onnxruntime", "torch"] and entry["exported"].endswith("Z")
    card = (mine / CARD).read_text()
    assert card == record.card(file_sha256(mine / WEIGHTS))  # the card still comes from the record
    assert "\n## Exported graphs\n" in card and card.index("## Exported graphs") < card.index("## Limitations")
    sha, size = entry["files"]["barrier.onnx"]["sha256"], entry["files"]["barrier.onnx"]["bytes"]
    assert f"| barrier.onnx | `{sha}` | {size} |" in card
    assert card_block(mine)["exports"] == record.exports


def test_exporting_the_same_folder_again_replaces_its_entry(published, template_dataset, tmp_path, monkeypatch):
    folder, _ = published  # named by path, in a zoo folder given by the test
    monkeypatch.chdir(tmp_path)
    assert export(folder, "exported", template_dataset, "--record") == 0
    first = load_barrier(folder).record.exports[0]
    assert first["folder"] == "exported"  # outside the card's folder: as given
    assert export(folder, "./exported/", template_dataset, "--record") == 0
    (again,) = load_barrier(folder).record.exports
    assert again["folder"] == "exported" and again["files"] == on_disk(tmp_path / "exported")
    assert again["files"]["barrier.onnx"] != first["files"]["barrier.onnx"]  # new graphs: they carry the rewritten weights' checksum
    assert export(folder, folder / "onnx", template_dataset, "--record") == 0
    assert [e["folder"] for e in load_barrier(folder).record.exports] == ["exported", "onnx"]
    assert (folder / CARD).read_text().count("| export.json | `sha256:") == 2


def test_the_shipped_zoo_is_refused_before_anything_is_written(own_zoo, template_dataset, tmp_path, capsys):
    shipped = default_cards_dir() / "bottles4-initial"
    before = contents(shipped)
    assert export("bottles4-initial", tmp_path / "x", template_dataset, "--record") == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("dcbf export-onnx: error: cannot record the export in the card of 'bottles4-initial': ")
    assert "in the zoo shipped with dcbf_zoo; copy it into your own zoo first" in line
    assert contents(shipped) == before and not (tmp_path / "x").exists()
    command = line.split("`")[1]  # the command the line gives does what it says
    assert command == f"mkdir -p {shlex.quote(str(own_zoo))} && cp -r {shlex.quote(str(shipped))} {shlex.quote(str(own_zoo))}/"
    subprocess.run(command, shell=True, check=True)
    assert exporting.recordable_folder("bottles4-initial") == own_zoo / "bottles4-initial"


def test_a_failed_check_writes_neither_the_graphs_nor_the_card(mine, template_dataset, tmp_path, capsys):
    before = contents(mine)
    assert export("test-tiny", tmp_path / "x", template_dataset, "--record", "--tolerance", "1e-12") == 2
    assert capsys.readouterr().err.rstrip().endswith("above the tolerance 1e-12; nothing written")
    assert contents(mine) == before and not (tmp_path / "x").exists()


def test_a_report_of_other_weights_is_refused_and_the_card_left_as_it_was(mine, template_dataset, tmp_path):
    report = exporting.export_onnx("test-tiny", tmp_path / "x", dataset=template_dataset, samples=SAMPLES)
    assert exporting.record_export("test-tiny", report) == mine
    before = contents(mine)  # recording rewrote the weights' metadata: the report's checksum is the old one
    with pytest.raises(exporting.ExportRecordError, match=r"the graphs were made from weights sha256:\w+, the card's are now sha256:\w+; export it again"):
        exporting.record_export("test-tiny", report)
    assert contents(mine) == before
