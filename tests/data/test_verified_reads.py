"""Readers verify what they read: every way the bytes can differ from what the manifest committed
is a DatasetError naming the file, from every reader; `validate` says the same, one line each."""

import json
import shutil
import time

import pytest
import yaml
import zarr

from readers import assert_every_reader_refuses

from dcbf_zoo.data import DatasetError, TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.export import export_hf
from dcbf_zoo.data.info import format_info
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.training.datamodule import BarrierDataModule


@pytest.fixture(scope="session")
def relabelled_template(template_dataset, tmp_path_factory):
    """The tiny dataset with a labels delta (r001: hold labels), made once."""
    root = tmp_path_factory.mktemp("relabelled") / "tiny"
    shutil.copytree(template_dataset, root)
    assert relabel(root, HoldLabelConfig(hold=10), progress=False) is not None
    return root


@pytest.fixture
def relabelled(relabelled_template, tmp_path):
    root = tmp_path / "tiny"
    shutil.copytree(relabelled_template, root)
    return root


def chunks(root, array):
    return sorted(p for p in (root / array / "c").rglob("*") if p.is_file())


def manifest_of(root):
    return json.loads((root / "manifest.json").read_text())


def write_manifest(root, manifest):
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2))


def test_a_deleted_chunk_is_named_by_every_reader(relabelled):
    victim = chunks(relabelled / "parts/base.zarr", "steps/objects")[0]
    victim.unlink()
    assert_every_reader_refuses(relabelled, r"part base .*disagrees with the manifest.s.*chunk files not on disk: .*parts/base.zarr/steps/objects/c/0/0/0")
    assert any("part base: content checksum" in line for line in validate_dataset(relabelled))


def test_deleted_episode_ends_do_not_make_the_base_vanish(relabelled):
    for chunk in chunks(relabelled / "parts/base.zarr", "episodes/ends"):
        chunk.unlink()
    assert_every_reader_refuses(relabelled, r"part base .*episodes/ends")


def test_a_deleted_override_chunk_does_not_flip_labels_silently(relabelled):
    chunks(relabelled / "parts/r001.zarr", "overrides/label")[0].unlink()
    assert_every_reader_refuses(relabelled, r"part r001 .*overrides/label")


def test_a_wrong_checksum_in_the_manifest_is_refused(relabelled):
    manifest = manifest_of(relabelled)
    manifest["parts"][1]["checksum"] = "sha256:" + "0" * 64
    write_manifest(relabelled, manifest)
    assert_every_reader_refuses(relabelled, r"part r001 .*disagrees with the manifest's sha256:0000")
    assert any("part r001: content checksum" in line for line in validate_dataset(relabelled))


@pytest.mark.parametrize("where", ["../elsewhere/r001.zarr", "/tmp/r001.zarr"])
def test_a_part_outside_the_folder_is_refused(relabelled, where):
    outside = (relabelled / where).resolve() if not where.startswith("/") else None
    if outside is not None:
        shutil.copytree(relabelled / "parts/r001.zarr", outside)
    manifest = manifest_of(relabelled)
    manifest["parts"][1]["path"] = where
    write_manifest(relabelled, manifest)
    assert_every_reader_refuses(relabelled, rf"part r001 is stored at '{where}', expected 'parts/r001.zarr' inside the dataset folder")
    assert f"manifest.json: part r001 is stored at '{where}', expected 'parts/r001.zarr' inside the dataset folder" in validate_dataset(relabelled)


def test_parts_reordered_with_their_parents_rewritten_are_refused(relabelled):
    from dcbf_zoo.data.collect import collect
    from factories import tiny_request

    collect(relabelled, tiny_request(episodes=1, seed=9), progress=False)  # r002, an episode delta
    manifest = manifest_of(relabelled)
    base, labels, episodes = manifest["parts"]
    labels["parent"], episodes["parent"] = "r002", "base"  # a consistent-looking chain: base, r002, r001
    manifest["parts"] = [base, episodes, labels]
    write_manifest(relabelled, manifest)
    assert_every_reader_refuses(relabelled, r"part #1 is 'r002', expected 'r001'")
    assert "manifest.json: part #1 is 'r002', expected 'r001' (parts must be base, r001, r002, ... in order)" in validate_dataset(relabelled)


def test_validate_names_override_objects_beyond_n(relabelled):
    group = zarr.open_group(str(relabelled / "parts/r001.zarr"), mode="r+")
    objects = group["overrides/object"][...]
    objects[0] = 4  # the base has 4 objects: 0..3
    group["overrides/object"][...] = objects
    found = validate_dataset(relabelled)
    assert any("part r001, array overrides/object: 1 indices outside their part's objects (first: object 4 of part #0, which has 4)" in line for line in found)


def test_validate_names_values_beyond_float32_and_beyond_any_table(relabelled):
    group = zarr.open_group(str(relabelled / "parts/base.zarr"), mode="r+")
    robot = group["steps/robot"][...]
    robot[5, 0] = 1e300
    group["steps/robot"][...] = robot
    state = group["steps/sim_state"][...]
    state[3, 0] = 1e300
    group["steps/sim_state"][...] = state
    found = "\n".join(validate_dataset(relabelled))
    assert "part base, array steps/robot: 1 values beyond 10000 in magnitude (largest 1e+300), expected metres on a table" in found
    assert "part base, array steps/sim_state: 1 values beyond 3.40282e+38 in magnitude (largest 1e+300), expected values that fit float32" in found


@pytest.mark.parametrize("field, value", [("license", "proprietary"), ("lineage", [])])
def test_validate_names_a_card_that_disagrees_with_the_manifest(relabelled, field, value):
    card = relabelled / "README.md"
    text = card.read_text()
    end = text.index("\n---", 4)
    fields = yaml.safe_load(text[4:end])
    fields[field] = value
    card.write_text("---\n" + yaml.safe_dump(fields, sort_keys=False) + text[end:])
    assert any(line.startswith(f"README.md: field {field} is ") for line in validate_dataset(relabelled))


def test_a_verified_part_is_not_hashed_again_until_a_file_changes(relabelled, monkeypatch):
    from dcbf_zoo.data import verify

    monkeypatch.setattr(verify, "RACY_NS", 20_000_000)
    time.sleep(0.03)  # the copy is older than the racy window (a part changed just before is not remembered)
    open_dataset(relabelled)  # verifies and remembers
    hashed = []
    monkeypatch.setattr(verify, "tree_checksum", lambda store: hashed.append(store) or "sha256:x")
    open_dataset(relabelled)
    assert hashed == []
    victim = chunks(relabelled / "parts/base.zarr", "steps/robot")[0]
    victim.write_bytes(victim.read_bytes())  # same bytes, new modification time: hashed again
    with pytest.raises(DatasetError):
        open_dataset(relabelled)
    assert len(hashed) == 1
