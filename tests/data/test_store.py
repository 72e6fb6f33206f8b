import json

import numpy as np
import pytest
import zarr

import dcbf_zoo
from dcbf_zoo.data import FORMAT_VERSION, DatasetError, DatasetLockedError, FormatVersionError, VersionNotFoundError, open_dataset
from dcbf_zoo.data.collect import collect
from dcbf_zoo.data.store import commit_part, label_overrides, labels_only, writer_lock
from dcbf_zoo.sim import ClutterWorld, SceneConfig

from factories import TINY_SCENE, tiny_request


def test_plain_zarr_reads_every_part_without_dcbf_zoo(dataset):
    code = (
        "import sys, json, zarr\n"
        f"root = {str(dataset)!r}\n"
        "manifest = json.load(open(root + '/manifest.json'))\n"
        "for part in manifest['parts']:\n"
        "    g = zarr.open_group(root + '/' + part['path'], mode='r')\n"
        "    print(part['id'], g.attrs['format'], g.attrs['format_version'], g['steps/objects'].shape, g['episodes/ends'][:].tolist())\n"
        "assert 'dcbf_zoo' not in sys.modules\n"
    )
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith(f"base dcbf_zoo.dataset {FORMAT_VERSION} (")


def test_episode_layout_and_scene_rebuild(dataset):
    version = dcbf_zoo.open_dataset(dataset)
    part = version.part("base")
    ends = part.ends
    assert len(ends) == 8 and np.all(np.diff(ends) > 0)
    assert part.read("steps/objects").shape == (ends[-1], 4, 4)
    spec = part.scene_spec(2)
    assert spec.n_objects == 4 and np.all((spec.mass >= 1.3) & (spec.mass <= 2.0))
    # the stored state of a step rebuilds the scene and replays the stored action exactly
    config = part.scene_config
    world = ClutterWorld(spec, config)
    rows = part.episode_rows(2)
    t = rows.start + 5
    world.set_state(part.sim_state(t))
    world.step(part.read("steps/action")[t])
    np.testing.assert_array_equal(world.get_state(), part.sim_state(t + 1))
    np.testing.assert_array_equal(world.object_states(), part.read("steps/objects")[t + 1])


def test_newest_version_by_default_and_older_versions_never_change(dataset):
    base = open_dataset(dataset)
    base_sum = base.checksum
    base_objects = base.part("base").read("steps/objects")
    collect(dataset, tiny_request(episodes=2, seed=9), progress=False)
    newest = open_dataset(dataset)
    assert newest.version == "r001" and newest.versions == ["base", "r001"]
    assert open_dataset(dataset, "base").checksum == base_sum
    np.testing.assert_array_equal(open_dataset(dataset, "base").part("base").read("steps/objects"), base_objects)
    assert newest.checksum != base_sum
    with pytest.raises(VersionNotFoundError, match=r"no version 'r007'; versions are \['base', 'r001'\]"):
        open_dataset(dataset, "r007")


def test_label_override_delta(dataset):
    from dcbf_zoo.data import build_transitions

    before = build_transitions(open_dataset(dataset))
    target = np.flatnonzero(before.index.label == 0)[:5]
    steps, objs = before.index.step[target], before.index.object[target]
    manifest = json.loads((dataset / "manifest.json").read_text())
    with writer_lock(dataset):
        commit_part(
            dataset,
            labels_only(label_overrides([0] * 5, steps, objs, [1] * 5)),
            kind="labels",
            producer={"type": "test", "name": "relabel"},
            config=SceneConfig.from_dict(TINY_SCENE),
        )
    after = build_transitions(open_dataset(dataset))
    key = lambda ts: {(int(s), int(o)): int(l) for s, o, l in zip(ts.index.step, ts.index.object, ts.index.label)}
    a, b = key(before), key(after)
    assert all(b[(int(s), int(o))] == 1 for s, o in zip(steps, objs))
    assert sum(a[k] != b[k] for k in a) == 5
    assert key(build_transitions(open_dataset(dataset, "base"))) == a  # the old version reads as before
    assert len(json.loads((dataset / "manifest.json").read_text())["parts"]) == len(manifest["parts"]) + 1


def test_unknown_format_version_is_refused_naming_both(dataset):
    group = zarr.open_group(str(dataset / "parts" / "base.zarr"), mode="r+")
    group.attrs["format_version"] = 99
    with pytest.raises(FormatVersionError, match="has format_version 99; this dcbf_zoo reads format_version 1, 2, 3, 4"):
        open_dataset(dataset)
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["format_version"] = 7
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(FormatVersionError, match="format_version 7; this dcbf_zoo reads format_version 1, 2, 3, 4"):
        open_dataset(dataset)


def test_a_second_writer_is_kept_out(dataset):
    with writer_lock(dataset):
        with pytest.raises(DatasetLockedError, match="is being written by pid"):
            collect(dataset, tiny_request(episodes=1, seed=3), progress=False)
    # once released, writing works again
    collect(dataset, tiny_request(episodes=1, seed=3), progress=False)


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="no manifest"):
        open_dataset(tmp_path)


def test_part_accessors_read_the_rows_asked_for(dataset):
    part = open_dataset(dataset).part("base")
    group = zarr.open_group(str(dataset / "parts" / "base.zarr"), mode="r")
    rows = part.episode_rows(1)
    picked = np.array([rows.start + 5, rows.start + 1, rows.start + 5])  # any order, repeats allowed
    for accessor, name in ((part.robot, "steps/robot"), (part.actions, "steps/action"), (part.objects, "steps/objects"), (part.sim_states, "steps/sim_state")):
        whole = group[name][...]
        np.testing.assert_array_equal(accessor(rows), whole[rows])
        np.testing.assert_array_equal(accessor(rows.start + 2), whole[rows.start + 2])
        np.testing.assert_array_equal(accessor(picked), whole[picked])
        assert accessor(np.zeros(0, np.int64)).shape == (0,) + whole.shape[1:]
    assert part.state_size == group["steps/sim_state"].shape[1]
    assert part.seed(1) == int(group["episodes/seed"][1])
    assert part.records_origins and part.origin(1) == (-1, -1) and part.context_rows(1) == 0  # collected, not branched
