import shutil

import pytest

from dcbf_zoo.evaluation.calibrate import CalibrationConfig, best_margin, calibrate, write_calibration
from dcbf_zoo.zoo.load import default_cards_dir, load_barrier


SWEEP = ["--margins", "0", "0.05", "--objects", "4", "--episodes", "2", "--workers", "1", "--quiet"]


def _card_files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_calibrate_prints_the_sweep_and_changes_the_card_only_with_write(tmp_path, capsys):
    from dcbf_zoo.cli import main

    shutil.copytree(default_cards_dir() / "bottles4-initial", tmp_path / "bottles4-initial")
    folder = tmp_path / "bottles4-initial"
    shipped = _card_files(folder)
    assert main(["calibrate", "--barrier", "bottles4-initial", "--cards-dir", str(tmp_path), *SWEEP]) == 0
    printed = capsys.readouterr().out
    assert "| margin | safe & reach @4 | total |" in printed and "card unchanged (--write records it)" in printed
    assert _card_files(folder) == shipped  # not a byte rewritten
    assert main(["calibrate", "--barrier", "bottles4-initial", "--cards-dir", str(tmp_path), *SWEEP, "--write"]) == 0
    assert f"written into {folder}" in capsys.readouterr().out
    barrier = load_barrier("bottles4-initial", cards_dir=tmp_path)  # card and metadata still agree
    cal = barrier.record.calibration
    assert [r["margin"] for r in cal["rows"]] == [0.0, 0.05] and cal["settings"]["seed"] == 20_000
    assert barrier.record.filter_defaults["margin"] == cal["margin"] == best_margin(cal["rows"])
    assert "### Filter margin (`dcbf calibrate`)" in (folder / "README.md").read_text()
    assert abs((folder / "model.safetensors").stat().st_size - len(shipped["model.safetensors"])) < 4096  # same weights


def test_the_library_sweeps_without_writing_and_writes_only_when_asked(tmp_path):
    shutil.copytree(default_cards_dir() / "bottles4-initial", tmp_path / "bottles4-initial")
    shipped = _card_files(tmp_path / "bottles4-initial")
    config = CalibrationConfig(margins=(0.0, 0.05), counts=(4,), episodes=1)
    result = calibrate("bottles4-initial", config, cards_dir=tmp_path, workers=1, progress=False)
    assert result.margin in (0.0, 0.05) and len(result.rows) == 2
    assert _card_files(tmp_path / "bottles4-initial") == shipped
    write_calibration("bottles4-initial", result, cards_dir=tmp_path)
    record = load_barrier("bottles4-initial", cards_dir=tmp_path).record
    assert record.calibration == result.as_record() and record.filter_defaults["margin"] == result.margin


def test_the_best_margin_has_the_most_successes_and_is_the_smallest_among_equals():
    rows = [{"margin": 0.0, "total": 3}, {"margin": 0.04, "total": 5}, {"margin": 0.08, "total": 5}]
    assert best_margin(rows) == 0.04


def test_bad_calibration_settings_are_named():
    with pytest.raises(ValueError, match="margins="):
        CalibrationConfig(margins=(-0.1,))
    with pytest.raises(ValueError, match="episodes=0"):
        CalibrationConfig(episodes=0)
