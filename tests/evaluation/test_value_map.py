"""`dcbf value-map` draws into runs/value-map/ unless told where."""

from dcbf_zoo.cli import main
from dcbf_zoo.evaluation.value_map import default_out


def test_the_default_picture_goes_under_runs_named_by_its_settings(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # runs/ is relative to where the command runs
    assert main(["value-map", "--barrier", "bottles4-initial", "--objects", "4", "--seed", "1", "--push-steps", "0"]) == 0
    expected = default_out(["bottles4-initial"], 4, 1, 0)
    assert expected.parts[:2] == ("runs", "value-map") and (tmp_path / expected).read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["runs"]  # nothing left in the working directory itself
    assert f"picture: {expected}" in capsys.readouterr().out
