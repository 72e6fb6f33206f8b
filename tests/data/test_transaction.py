"""`store.transaction`: the one way a producer writes a dataset (lock, recovery, idempotency,
staging, commit), checked with a tiny producer of its own."""

import hashlib

import numpy as np
import pytest

from dcbf_zoo.data import DatasetError, DatasetLockedError, open_dataset
from dcbf_zoo.data.format import LOCK_FILE, STAGING_DIR, TMP_DIR
from dcbf_zoo.data.store import label_overrides, labels_only, open_staging, transaction, writer_lock
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.sim import SceneConfig

from factories import TINY_SCENE

RUN = "test-0123456789abcdef"


def files(root):
    """Every file of the dataset but its lock, and a hash of its bytes."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != LOCK_FILE
    }


def relabel_five(root, run=RUN, fail_before_commit=False, **commit):
    """A tiny producer: five samples of the base marked unsafe, as a labels delta."""
    with transaction(root, run) as tx:
        if tx.committed:
            return tx.committed
        staging = tx.staging({"what": "five"}, "job_{k:06d}.npz", what="test run")
        open_staging(staging, resume=True)
        staging.path(0).write_bytes(b"finished job")
        if fail_before_commit:
            raise RuntimeError("the producer failed")
        part = labels_only(label_overrides([0] * 5, np.arange(5), [0] * 5, [1] * 5))
        return tx.commit(part, kind="labels", producer={"type": "test", "name": "five"}, config=SceneConfig.from_dict(TINY_SCENE), **commit)


def test_a_producer_commits_through_it_and_a_rerun_of_the_same_run_writes_nothing(dataset):
    entry = relabel_five(dataset, command="test five")
    assert entry["id"] == "r001" and entry["kind"] == "labels" and "already_committed" not in entry
    assert list(entry["producer"]) == ["type", "name", "run", "command"]  # the run stamped, then the command
    assert entry["producer"]["run"] == RUN and entry["producer"]["command"] == "test five"
    assert not (dataset / STAGING_DIR / RUN).exists()  # the run's staging goes once it is committed
    assert validate_dataset(dataset) == []
    before = files(dataset)

    again = relabel_five(dataset, command="test five")
    assert again["already_committed"] and again["id"] == "r001"
    assert files(dataset) == before
    assert open_dataset(dataset).versions == ["base", "r001"]


def test_a_failure_inside_leaves_the_dataset_as_it_was_keeps_the_staging_and_releases_the_lock(dataset):
    before = files(dataset)
    with pytest.raises(RuntimeError, match="the producer failed"):
        relabel_five(dataset, fail_before_commit=True)
    staged = dataset / STAGING_DIR / RUN / "job_000000.npz"
    assert staged.exists()  # kept for a resume of the run
    assert {k: v for k, v in files(dataset).items() if not k.startswith(STAGING_DIR)} == before
    with writer_lock(dataset):  # DatasetLockedError if the transaction still held it
        pass
    assert relabel_five(dataset)["id"] == "r001"  # the same run, resumed, then committed


def test_the_lock_is_held_for_the_whole_transaction(dataset):
    with transaction(dataset, RUN) as tx:
        assert tx.part_id == "r001" and tx.part_index == 1 and not tx.begins_dataset
        with pytest.raises(DatasetLockedError, match="is being written by pid"):
            relabel_five(dataset, run="test-another-run")
    assert relabel_five(dataset, run="test-another-run")["id"] == "r001"


def test_entering_finishes_an_interrupted_commit(dataset):
    entry = relabel_five(dataset)
    (dataset / TMP_DIR / "r002-dead.zarr").mkdir(parents=True)  # a part a killed writer never named
    (dataset / STAGING_DIR / RUN).mkdir(parents=True)  # a committed run's staging, left by a kill after its commit
    (dataset / STAGING_DIR / "test-not-yet-committed").mkdir()
    with transaction(dataset, "test-something-else") as tx:
        assert tx.committed is None and tx.manifest["parts"][-1]["id"] == entry["id"]
    assert not (dataset / TMP_DIR).exists()
    assert not (dataset / STAGING_DIR / RUN).exists()
    assert (dataset / STAGING_DIR / "test-not-yet-committed").exists()  # kept for its resume


def test_a_run_commits_once_and_recognise_finds_its_earlier_part(dataset):
    config = SceneConfig.from_dict(TINY_SCENE)
    part = labels_only(label_overrides([0], [0], [0], [1]))
    with transaction(dataset, RUN) as tx:
        tx.commit(part, kind="labels", producer={"type": "test"}, config=config)
        with pytest.raises(DatasetError, match="commits one part"):
            tx.commit(part, kind="labels", producer={"type": "test"}, config=config)
    newest = lambda manifest: manifest["parts"][-1] if manifest["parts"][-1]["producer"]["type"] == "test" else None
    with transaction(dataset, "test-a-new-name-for-it", recognise=newest) as tx:
        assert tx.committed["id"] == "r001" and tx.committed["already_committed"]


def test_a_transaction_into_an_empty_folder_begins_a_dataset(tmp_path):
    root = tmp_path / "new"
    with transaction(root, RUN, name="fresh") as tx:
        assert tx.begins_dataset and tx.part_id == "base" and tx.manifest["name"] == "fresh"
    assert not (root / "manifest.json").exists()  # nothing committed, nothing published
