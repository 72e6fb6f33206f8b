import shutil

import pytest

from dcbf_zoo.evaluation.calibrate import CalibrationConfig, best_margin, calibrate
from dcbf_zoo.zoo.load import default_cards_dir, load_barrier


def test_calibration_writes_the_best_margin_and_its_sweep_into_the_card(tmp_path, capsys):
    from dcbf_zoo.cli import main

    shutil.copytree(default_cards_dir() / "bottles4-initial", tmp_path / "bottles4-initial")
    before = (tmp_path / "bottles4-initial" / "model.safetensors").stat().st_size
    assert main(["calibrate", "bottles4-initial", "--cards-dir", str(tmp_path), "--margins", "0", "0.05",
                 "--objects", "4", "--episodes", "2", "--workers", "1", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| margin | safe & reach @4 | total |" in printed and "written into its card" in printed
    barrier = load_barrier("bottles4-initial", cards_dir=tmp_path)  # card and metadata still agree
    cal = barrier.record.calibration
    assert [r["margin"] for r in cal["rows"]] == [0.0, 0.05] and cal["settings"]["seed"] == 20_000
    assert barrier.record.filter_defaults["margin"] == cal["margin"] == best_margin(cal["rows"])
    assert "### Filter margin (`dcbf calibrate`)" in (tmp_path / "bottles4-initial" / "README.md").read_text()
    assert abs((tmp_path / "bottles4-initial" / "model.safetensors").stat().st_size - before) < 4096  # same weights


def test_the_best_margin_has_the_most_successes_and_is_the_smallest_among_equals():
    rows = [{"margin": 0.0, "total": 3}, {"margin": 0.04, "total": 5}, {"margin": 0.08, "total": 5}]
    assert best_margin(rows) == 0.04


def test_bad_calibration_settings_are_named():
    with pytest.raises(ValueError, match="margins="):
        CalibrationConfig(margins=(-0.1,))
    with pytest.raises(ValueError, match="episodes=0"):
        CalibrationConfig(episodes=0)
