"""`dcbf collect --heading LOW HIGH`: tasks drawn at headings in a range; a bad range is one line."""

from __future__ import annotations

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset
from dcbf_zoo.sim import SceneConfig


def test_collect_draws_its_tasks_in_the_heading_range_and_its_card_says_how(tmp_path):
    args = ["collect", "--out", str(tmp_path / "ds"), "--objects", "4", "--area", "0.4", "0.4", "--heading", "-180", "180",
            "--episodes", "2", "--workers", "1", "--quiet"]
    assert main(args) == 0
    part = open_dataset(tmp_path / "ds").part("base")
    assert part.scene_config == SceneConfig(n_objects=4, area=(0.4, 0.4), heading=(-180.0, 180.0))
    assert all(part.scene_spec(e).heading != 0.0 for e in range(2))
    assert "--area 0.4 0.4 --heading -180 180 --episodes" in (tmp_path / "ds" / "README.md").read_text()


def test_a_bad_heading_range_is_refused_in_one_line(tmp_path, capsys):
    for bad in (["abc", "10"], ["10", "400"]):
        assert main(["collect", "--out", str(tmp_path / "ds"), "--episodes", "1", "--heading", *bad]) == 2
        assert capsys.readouterr().err.strip().startswith("dcbf collect: error: argument --heading: got ")
    assert main(["collect", "--out", str(tmp_path / "ds"), "--episodes", "1", "--heading", "90", "10"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dcbf collect: error: SceneConfig.heading=(90.0, 10.0) is out of range") and "\n" not in err
    assert not (tmp_path / "ds").exists()
