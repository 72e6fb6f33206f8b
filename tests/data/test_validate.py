import json

import numpy as np
import yaml
import zarr

from dcbf_zoo.cli import main
from dcbf_zoo.data.collect import collect
from dcbf_zoo.data.validate import validate_dataset

from factories import tiny_request


def problems_of(path) -> str:
    return "\n".join(validate_dataset(path))


def test_a_fresh_dataset_is_valid(dataset, capsys):
    assert validate_dataset(dataset) == []
    assert main(["dataset", "validate", "--dataset", str(dataset)]) == 0
    assert "valid" in capsys.readouterr().out


def test_a_flipped_byte_in_a_chunk(dataset, capsys):
    chunk = max((p for p in (dataset / "parts/base.zarr/steps/objects").rglob("*") if p.is_file() and p.name != "zarr.json"), key=lambda p: p.stat().st_size)
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    found = problems_of(dataset)
    assert "part base: content checksum sha256:" in found and "disagrees with the manifest's sha256:" in found
    assert "part base, array steps/objects: cannot be read" in found
    assert main(["dataset", "validate", "--dataset", str(dataset)]) == 1
    assert "part base, array steps/objects" in capsys.readouterr().out


def test_a_missing_part(dataset):
    collect(dataset, tiny_request(episodes=1, seed=4), progress=False)
    import shutil

    shutil.rmtree(dataset / "parts" / "r001.zarr")
    assert "part r001: store parts/r001.zarr is missing" in problems_of(dataset)


def rewrite(dataset, name, data):
    group = zarr.open_group(str(dataset / "parts/base.zarr"), mode="r+")
    group.create_array(name, data=data, overwrite=True)


def test_a_wrong_dtype(dataset):
    group = zarr.open_group(str(dataset / "parts/base.zarr"), mode="r")
    rewrite(dataset, "steps/robot", group["steps/robot"][...].astype(np.float32))
    assert "part base, array steps/robot: dtype float32, expected float64" in problems_of(dataset)


def test_a_truncated_array(dataset):
    group = zarr.open_group(str(dataset / "parts/base.zarr"), mode="r")
    objects = group["steps/objects"][...]
    rewrite(dataset, "steps/objects", objects[:-7])
    n = len(objects)
    assert f"part base, array steps/objects: shape ({n - 7}, 4, 4) ({n - 7} rows), expected ({n}, 4, 4)" in problems_of(dataset)


def test_non_finite_values_and_bad_tilt(dataset):
    group = zarr.open_group(str(dataset / "parts/base.zarr"), mode="r")
    objects = group["steps/objects"][...]
    objects[3, 1, 0] = np.nan
    objects[4, 0, 3] = 4.0
    rewrite(dataset, "steps/objects", objects)
    found = problems_of(dataset)
    assert "part base, array steps/objects: 1 non-finite values, expected all finite" in found
    assert "part base, array steps/objects: tilt (field 3) in [0.000, 4.000] rad, expected within [0, pi]" in found


def test_non_monotonic_episode_ends(dataset):
    group = zarr.open_group(str(dataset / "parts/base.zarr"), mode="r")
    ends = group["episodes/ends"][...]
    ends[1], ends[2] = ends[2], ends[1]
    rewrite(dataset, "episodes/ends", ends)
    assert "part base, array episodes/ends: not strictly increasing" in problems_of(dataset)


def test_a_card_missing_a_field(dataset):
    card = (dataset / "README.md").read_text()
    front, body = card[4:].split("\n---", 1)
    fields = yaml.safe_load(front)
    del fields["license"]
    (dataset / "README.md").write_text("---\n" + yaml.safe_dump(fields, sort_keys=False) + "---" + body)
    assert "README.md: front matter lacks field 'license'" in problems_of(dataset)


def test_a_card_whose_counts_disagree(dataset):
    card = (dataset / "README.md").read_text()
    (dataset / "README.md").write_text(card.replace("episodes: 8", "episodes: 9", 1))
    assert "README.md: field counts is" in problems_of(dataset)


def test_a_manifest_whose_checksum_disagrees(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["parts"][0]["checksum"] = "sha256:" + "0" * 64
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    assert "disagrees with the manifest's sha256:000000" in problems_of(dataset)


def test_manifest_counts_must_match_the_arrays(dataset):
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["parts"][0]["counts"]["unsafe"] += 1
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    assert "part base: manifest counts disagree with the arrays" in problems_of(dataset)
