import json

import lightning as L
import pytest
import torch
import yaml
from huggingface_hub import ModelCard
from safetensors.torch import load_file, save_file

from dcbf_zoo.cli import main
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.zoo import BarrierLoadError, list_barriers, load_barrier, publish


@pytest.fixture(scope="module")
def trained(template_dataset, tmp_path_factory):
    """A real checkpoint of a tiny barrier trained for two epochs on the tiny dataset."""
    root = tmp_path_factory.mktemp("trained")
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=str(template_dataset), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(history=6, lstm_hidden=8, robot_hidden=(8,), head_hidden=(16,))
    trainer = L.Trainer(max_epochs=2, accelerator="cpu", logger=False, default_root_dir=root, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=dm)
    checkpoint = root / "tiny.ckpt"
    trainer.save_checkpoint(checkpoint)
    return checkpoint, module


@pytest.fixture
def published(trained, tmp_path):
    checkpoint, module = trained
    folder = publish(checkpoint, "test-tiny", cards_dir=tmp_path / "cards", command="python recipes/train.py fit --config x.yaml")
    return folder, module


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
    assert main(["zoo", "list", "--cards-dir", str(folder.parent)]) == 0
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


def rewrite_card(folder, edit):
    text = (folder / "README.md").read_text()
    front, body = text[4:].split("\n---", 1)
    fields = yaml.safe_load(front)
    edit(fields)
    (folder / "README.md").write_text("---\n" + yaml.safe_dump(fields, sort_keys=False) + "---" + body)


def test_a_card_whose_config_disagrees_is_refused(published):
    folder, _ = published
    rewrite_card(folder, lambda f: f["dcbf"]["config"].update(lstm_hidden=32))
    with pytest.raises(BarrierLoadError, match="the card's config .* disagrees with the weights'"):
        load_barrier(folder)


def test_weights_whose_shapes_disagree_with_the_config_are_refused(published):
    from safetensors import safe_open

    from dcbf_zoo.zoo.publish import file_sha256

    folder, _ = published
    path = folder / "model.safetensors"
    with safe_open(str(path), framework="pt") as handle:
        meta = handle.metadata()
    tensors = load_file(str(path))
    tensors["head.0.weight"] = torch.zeros(3, 3)
    save_file(tensors, str(path), metadata=meta)
    rewrite_card(folder, lambda f: f["dcbf"].update(weights_sha256=file_sha256(path)))
    with pytest.raises(BarrierLoadError, match=r"head.0.weight is \(3, 3\), expected"):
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
    assert main(["publish", str(checkpoint), "--name", "test-margin", "--cards-dir", str(tmp_path), "--margin", "0.02"]) == 0
    barrier = load_barrier("test-margin", cards_dir=tmp_path)
    assert barrier.record.filter_defaults["margin"] == 0.02
    assert SafetyFilter(barrier).config.margin == 0.02
    assert SafetyFilter(barrier, margin=0.0).config.margin == 0.0  # the caller's word wins
