"""Datasets made hostile on purpose (issue 25): a fooled verification cache, links out of the
folder, forged values behind fixed checksums, malformed manifests and cards, bad imports and a
power cut during a commit. `validate` and every reader agree on each: one line naming the file,
array or field and what was expected; a dataset that was valid before a refused write stays valid."""

import json
import os
import shutil
import time

import pyarrow.parquet as pq
import pytest
import zarr

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset
from dcbf_zoo.data import verify
from dcbf_zoo.data.card import write_card
from dcbf_zoo.data.collect import collect
from dcbf_zoo.data.steps import write_steps
from dcbf_zoo.data.store import commit_part, label_overrides, labels_only, writer_lock
from dcbf_zoo.data.validate import validate_dataset

from factories import tiny_request
from readers import assert_every_reader_refuses


def validate_says(root, capsys, text):
    """`dcbf dataset validate` lists the problem and exits 1, never a crash (2)."""
    assert main(["dataset", "validate", "--dataset", str(root)]) == 1
    out = capsys.readouterr().out
    assert text in out, out
    return out


def manifest_of(root):
    return json.loads((root / "manifest.json").read_text())


def largest_chunk(store, array):
    return max((p for p in (store / array / "c").rglob("*") if p.is_file()), key=lambda p: p.stat().st_size)


# -- 1. the verification cache ------------------------------------------------------------


def test_a_chunk_replaced_at_its_size_with_its_mtime_restored_is_hashed_again(dataset, monkeypatch):
    monkeypatch.setattr(verify, "RACY_NS", 20_000_000, raising=False)
    time.sleep(0.03)  # the copy is older than the racy window: the first read is remembered
    open_dataset(dataset)
    assert str((dataset / "parts/base.zarr").resolve()) in verify._read_cache()
    victim = largest_chunk(dataset / "parts/base.zarr", "steps/objects")
    before = victim.stat()
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))
    os.utime(victim, ns=(before.st_atime_ns, before.st_mtime_ns))  # `touch -r`: size and mtime as they were
    assert (victim.stat().st_size, victim.stat().st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    assert_every_reader_refuses(dataset, r"part base .*content checksum .* disagrees with the manifest's")


def test_a_part_changed_within_the_racy_window_is_not_remembered(dataset):
    """A file changed in the same clock tick as its verification would keep its ctime: such a part
    is hashed again next time, as git treats a racily clean index entry."""
    open_dataset(dataset)  # the fixture copied it a moment ago
    assert str((dataset / "parts/base.zarr").resolve()) not in verify._read_cache()


# -- 2. links out of the dataset folder ---------------------------------------------------


def _link_part(root, outside):
    shutil.move(root / "parts/base.zarr", outside)
    (root / "parts/base.zarr").symlink_to(outside)
    return "parts/base.zarr"


def _link_parts(root, outside):
    shutil.move(root / "parts", outside)
    (root / "parts").symlink_to(outside)
    return "parts"


def _link_chunk(root, outside):
    chunk = largest_chunk(root / "parts/base.zarr", "episodes/radius")
    shutil.move(chunk, outside)
    chunk.symlink_to(outside)
    return chunk.relative_to(root).as_posix()


@pytest.mark.parametrize("link", [_link_part, _link_parts, _link_chunk], ids=["part", "parts", "chunk"])
def test_a_part_linked_out_of_the_dataset_folder_is_refused(dataset, tmp_path, capsys, link):
    where = link(dataset, tmp_path / "elsewhere")
    message = f"part base: {where} is a symbolic link (to {tmp_path / 'elsewhere'})"
    validate_says(dataset, capsys, message)
    assert_every_reader_refuses(dataset, rf"part base: {where} is a symbolic link")


# -- 3. forged values behind fixed checksums ----------------------------------------------


def forge(root, part_id, name, change):
    """Change array `name` of a part and fix the manifest's checksum and the card to match, as
    an attacker who knows the format would: only the values themselves are left to catch it."""
    group = zarr.open_group(str(root / f"parts/{part_id}.zarr"), mode="r+")
    values = group[name][...]
    change(values)
    group[name][...] = values
    manifest = manifest_of(root)
    entry = next(p for p in manifest["parts"] if p["id"] == part_id)
    entry["checksum"] = verify.tree_checksum(root / entry["path"])
    (root / "manifest.json").write_text(json.dumps(manifest, indent=2))
    write_card(root, manifest)


def cell(index, value):
    return lambda values: values.__setitem__(index, value)


FORGED = {
    "radius below 0": ("episodes/radius", cell((3, 1), -0.01), "-0.01 at episode 3, object 1; expected > 0 m"),
    "radius 0": ("episodes/radius", cell((0, 2), 0.0), "0 at episode 0, object 2; expected > 0 m"),
    "push height -5": ("steps/push_height", cell(slice(None), -5.0), "-5 at step 0 (and"),
    "negative mass": ("episodes/mass", cell((5, 0), -1.5), "-1.5 at episode 5, object 0; expected > 0 kg"),
    "negative friction": ("episodes/friction", cell((2, 3), -0.2), "-0.2 at episode 2, object 3; expected >= 0"),
    "negative static friction": ("episodes/static_friction", cell((1, 1), -0.5), "-0.5 at episode 1, object 1; expected >= 0"),
    "origin part 99": ("episodes/origin_part", cell(3, 99), "99 at episode 3; expected -1 (an episode started at reset)"),
}


@pytest.mark.parametrize("case", sorted(FORGED))
def test_forged_values_with_fixed_checksums_are_refused(dataset, capsys, case):
    name, change, expected = FORGED[case]
    forge(dataset, "base", name, change)
    validate_says(dataset, capsys, f"part base, array {name}: {expected}")
    assert_every_reader_refuses(dataset, rf"part base .*array {name}: {expected[:12]}")


def test_a_label_override_of_object_minus_one_is_not_read_as_the_last_object(dataset, capsys):
    config = open_dataset(dataset).parts[0].scene_config
    with writer_lock(dataset):
        commit_part(dataset, labels_only(label_overrides([0], [5], [-1], [1])), kind="labels",
                    producer={"type": "labels", "name": "hand-made"}, config=config)
    validate_says(dataset, capsys, "part r001, array overrides/object: 1 indices outside their part's objects (first: object -1 of part #0")
    assert_every_reader_refuses(dataset, r"part r001 .*array overrides/object: 1 indices outside their part's objects \(first: object -1")


# -- 4. malformed manifests ---------------------------------------------------------------


def _parts_an_int(manifest):
    manifest["parts"] = 5


def _entry_a_string(manifest):
    manifest["parts"][0] = "base"


def _entry_a_list(manifest):
    manifest["parts"][0] = ["base", "parts/base.zarr"]


def _no_name(manifest):
    del manifest["name"]


def _counts_a_string(manifest):
    manifest["parts"][0]["counts"] = "many"


MANIFESTS = {
    "parts an int": (_parts_an_int, "manifest.json: 'parts' is 5, expected a list of parts"),
    "entry a string": (_entry_a_string, "manifest.json: part #0 is 'base', expected an object with the fields id, kind"),
    "entry a list": (_entry_a_list, "manifest.json: part #0 is ['base', 'parts/base.zarr'], expected an object"),
    "no name": (_no_name, "manifest.json: 'name' is missing, expected the dataset's name"),
    "counts a string": (_counts_a_string, "manifest.json: part #0 field counts is 'many', expected an object of"),
}


@pytest.mark.parametrize("case", sorted(MANIFESTS))
def test_a_malformed_manifest_is_listed_not_a_crash(dataset, capsys, case):
    change, message = MANIFESTS[case]
    manifest = manifest_of(dataset)
    change(manifest)
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    validate_says(dataset, capsys, message)
    assert_every_reader_refuses(dataset, message.split(": ", 1)[1][:30].replace("[", r"\[").replace("(", r"\("))


def test_a_manifest_nested_deeply_is_listed_not_a_crash(dataset, capsys):
    (dataset / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    validate_says(dataset, capsys, "manifest.json: JSON nested too deeply")
    assert_every_reader_refuses(dataset, "JSON nested too deeply")


# -- 5. a YAML alias bomb in the card -----------------------------------------------------


def test_a_billion_laughs_card_is_refused_at_once(dataset, capsys):
    laughs = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    laughs += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 10)]
    card = (dataset / "README.md").read_text()
    front_end = card.index("\n---", 4)
    front = card[4:front_end].replace("counts:", "counts: *a9\nold_counts:", 1)
    (dataset / "README.md").write_text("---\n" + "\n".join(laughs) + "\n" + front + card[front_end:])
    started = time.perf_counter()
    validate_says(dataset, capsys, "README.md: YAML alias *a0 at line 3; cards may not use aliases")
    assert time.perf_counter() - started < 10


# -- 6. imports that would break a dataset ------------------------------------------------


@pytest.fixture
def steps_file(dataset, tmp_path):
    written, _ = write_steps(open_dataset(dataset), tmp_path / "steps", parquet=True)
    return written


def dcbf_import(capsys, src, out, *extra, license="cc-by-4.0"):
    code = main(["dataset", "import", "--steps", str(src), "--out", str(out), "--license", license, "--source", "a test table", *extra])
    return code, capsys.readouterr().err


def unchanged(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


def test_an_append_under_another_licence_is_refused_and_the_dataset_kept(steps_file, tmp_path, capsys):
    assert dcbf_import(capsys, steps_file, tmp_path / "ds")[0] == 0
    before = unchanged(tmp_path / "ds")
    code, err = dcbf_import(capsys, steps_file, tmp_path / "ds", "--append", license="mit")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "licence mit differs from the dataset's licence cc-by-4.0" in err
    assert unchanged(tmp_path / "ds") == before and validate_dataset(tmp_path / "ds") == []


def test_an_output_inside_another_dataset_is_refused(steps_file, dataset, capsys):
    before = unchanged(dataset)
    code, err = dcbf_import(capsys, steps_file, dataset / "parts/base.zarr")
    assert code == 2 and f"{dataset / 'parts/base.zarr'} lies inside the dataset {dataset}" in err
    code, err = dcbf_import(capsys, steps_file, dataset / "parts/new")
    assert code == 2 and "lies inside the dataset" in err
    assert unchanged(dataset) == before and validate_dataset(dataset) == []


def test_a_misspelt_column_is_refused_naming_it_and_the_known_ones(steps_file, tmp_path, capsys):
    table = pq.read_table(str(steps_file))
    pq.write_table(table.append_column("lables", table.column("history_only")), str(tmp_path / "misspelt.parquet"))
    code, err = dcbf_import(capsys, tmp_path / "misspelt.parquet", tmp_path / "ds")
    assert code == 2 and "unknown column(s) lables; the steps table's columns are episode_index, step, robot" in err
    assert not (tmp_path / "ds").exists()


@pytest.mark.parametrize("name", ["../evil", "evil\nname: injected", "evil/inner", ".hidden", ""])
def test_a_name_that_is_not_a_plain_dataset_name_is_refused(steps_file, tmp_path, capsys, name):
    code, err = dcbf_import(capsys, steps_file, tmp_path / "ds", "--name", name)
    assert code == 2 and f"dataset name {name!r}: expected " in err
    assert not (tmp_path / "ds").exists() and not (tmp_path / "evil").exists()


# -- 7. a part is durable before the manifest names it ------------------------------------


def test_every_file_of_a_part_is_fsynced_before_its_rename_and_the_folder_after(dataset, monkeypatch):
    """A power cut cannot be simulated: the order of the system calls is what makes it safe."""
    events, opened = [], {}
    real_open, real_fsync, real_rename = os.open, os.fsync, os.rename

    def open_(path, flags, *args, **kwargs):
        fd = real_open(path, flags, *args, **kwargs)
        opened[fd] = str(path)
        return fd

    def fsync(fd):
        events.append(("fsync", opened.get(fd, f"fd {fd}")))
        real_fsync(fd)

    def rename(src, dst):
        events.append(("rename", str(src), str(dst)))
        real_rename(src, dst)

    for name, fake in (("open", open_), ("fsync", fsync), ("rename", rename)):
        monkeypatch.setattr(os, name, fake)
    collect(dataset, tiny_request(episodes=1, seed=9), progress=False)
    final = dataset / "parts/r001.zarr"
    renamed = next(i for i, e in enumerate(events) if e[0] == "rename" and e[2] == str(final))
    tmp = events[renamed][1]
    before = {e[1] for e in events[:renamed] if e[0] == "fsync"}
    after = {e[1] for e in events[renamed:] if e[0] == "fsync"}
    inside = [p.relative_to(final).as_posix() for p in final.rglob("*")]
    assert inside and all(os.path.join(tmp, rel) in before for rel in inside)  # every file and folder
    assert tmp in before and str(dataset / "parts") in after
