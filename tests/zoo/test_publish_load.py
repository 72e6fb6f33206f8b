import json

import pytest
import torch
from huggingface_hub import ModelCard

from dcbf_zoo.cli import main
from dcbf_zoo.zoo import BarrierLoadError, list_barriers, load_barrier, publish


def test_publish_then_load_gives_bit_identical_outputs(published):
    folder, module = published
    barrier = load_barrier(folder)
    history, robot = torch.randn(32, 6, 4) * 0.05, torch.randn(32, 2) * 0.2
    module.barrier.eval()
    with torch.no_grad():
        assert torch.equal(barrier(robot, history), module.barrier(robot, history))
    assert barrier.record.name == "test-tiny"
    assert barrier.record.dataset["version"] == "base" and barrier.record.dataset["checksum"].startswith("sha256:")


def test_load_by_name_from_a_cards_folder_and_zoo_list(published, capsys):
    folder, _ = published
    assert load_barrier("test-tiny", cards_dir=folder.parent).record.parameters > 0
    assert [r.name for r in list_barriers(folder.parent)] == ["test-tiny"]
    assert main(["zoo", "--cards-dir", str(folder.parent)]) == 0
    out = capsys.readouterr().out
    assert "| test-tiny | tiny@base |" in out
    with pytest.raises(BarrierLoadError, match="no published barrier 'nope'"):
        load_barrier("nope", cards_dir=folder.parent)


def test_the_card_is_a_hugging_face_model_card(published):
    folder, _ = published
    card = ModelCard.load(folder / "README.md")
    data = card.data.to_dict()
    assert data["license"] == "apache-2.0" and data["library_name"] == "dcbf_zoo"
    assert data["datasets"] == ["tiny"] and "robotics" in data["tags"]
    results = card.data.eval_results
    assert {r.metric_name for r in results} >= {"validation accuracy on safe samples (B >= 0)", "validation balanced accuracy"}
    text = (folder / "README.md").read_text()
    for section in ("## Intended use", "## Training", "python recipes/train.py fit --config x.yaml", "## Results", "## Limitations"):
        assert section in text


def test_metadata_carries_config_dataset_and_code_version(published):
    from safetensors import safe_open

    folder, _ = published
    with safe_open(str(folder / "model.safetensors"), framework="pt") as handle:
        meta = handle.metadata()
    assert json.loads(meta["dcbf.config"])["history"] == 6
    assert json.loads(meta["dcbf.dataset"])["name"] == "tiny"
    assert meta["dcbf.code_version"]


def test_tampered_weights_are_refused(published):
    folder, _ = published
    data = bytearray((folder / "model.safetensors").read_bytes())
    data[-5] ^= 0x01
    (folder / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(BarrierLoadError, match="checksum sha256:.* disagrees with the card's"):
        load_barrier(folder)


def test_publish_refuses_a_bad_name_and_a_foreign_checkpoint(trained, tmp_path):
    checkpoint, _ = trained
    with pytest.raises(ValueError, match="barrier name 'Bad Name'"):
        publish(checkpoint, "Bad Name", cards_dir=tmp_path)
    torch.save({"state_dict": {}}, tmp_path / "other.ckpt")
    with pytest.raises(ValueError, match="not a checkpoint of dcbf_zoo's BarrierModule"):
        publish(tmp_path / "other.ckpt", "other", cards_dir=tmp_path)


def test_a_published_margin_travels_in_the_card_and_the_filter_takes_it(trained, tmp_path):
    from dcbf_zoo.runtime import SafetyFilter

    checkpoint, _ = trained
    assert main(["publish", "--checkpoint", str(checkpoint), "--barrier", "test-margin", "--cards-dir", str(tmp_path), "--margin", "0.02"]) == 0
    barrier = load_barrier("test-margin", cards_dir=tmp_path)
    assert barrier.record.filter_defaults["margin"] == 0.02
    assert SafetyFilter(barrier).config.margin == 0.02
    assert SafetyFilter(barrier, margin=0.0).config.margin == 0.0  # the caller's word wins


def test_a_published_card_records_the_versions_that_trained_it(published):
    from dcbf_zoo._version import describe, stack_versions

    folder, _ = published
    record = load_barrier(str(folder)).record
    assert record.versions == stack_versions()
    assert f"| made with | {describe(stack_versions())} |" in (folder / "README.md").read_text()
