"""`dcbf explain` on a task, on recorded steps and on a dataset episode; `dcbf render --fan`."""

import numpy as np
import pytest

from dcbf_zoo.cli import build_parser, main
from dcbf_zoo.evaluation.recorded_steps import RecordedSteps, write_recorded

BARRIER = "bottles4-hold10-refined-s0.01"


def test_explain_a_task_prints_its_story_and_writes_the_plot_and_the_value_map(tmp_path, capsys):
    out = tmp_path / "story.png"
    argv = ["explain", "--objects", "4", "--seed", "2", "--heading", "90", "--barrier", BARRIER, "--out", str(out), "--value-map", "20"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert f"{BARRIER} on 4 bottles, seed 2, sphere, heading 90°:" in printed and "closed loop" in printed
    for heading in ("frozen spells", "fallbacks", "tips (tilt reached 15°)"):
        assert heading in printed
    assert f"picture: {out}" in printed and f"value map: {tmp_path / 'story_step20.png'}" in printed
    assert out.stat().st_size > 0 and (tmp_path / "story_step20.png").stat().st_size > 0


def test_explain_recorded_steps_replays_them_through_the_filter(tmp_path, capsys):
    # a robot driven straight at a bottle 12 cm ahead, and logged: the filter would have stopped it
    robot = np.column_stack([np.arange(12) * 0.01, np.zeros(12)])
    objects = np.tile([[0.2, 0.0, 0.1, 0.0], [0.0, 0.4, 0.1, 0.0]], (12, 1, 1))
    steps = write_recorded(tmp_path / "logged.csv", RecordedSteps(robot=robot, nominal=np.tile([0.01, 0.0], (12, 1)), objects=objects))
    out = tmp_path / "logged.png"
    assert main(["explain", "--steps", str(steps), "--barrier", BARRIER, "--margin", "0.5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "logged.csv (filtered by" in printed and "replayed" in printed and "margin 0.5" in printed
    assert "12 steps" in printed and out.exists()


def test_explain_a_dataset_episode_and_write_a_rerun_recording(dataset, tmp_path, capsys):
    pytest.importorskip("rerun", reason='rerun-sdk is the optional viewer extra: pip install "dcbf_zoo[viewer]"')
    recording = tmp_path / "episode.rrd"
    argv = ["explain", "--dataset", str(dataset), "--episode", "1", "--barrier", BARRIER, "--out", str(tmp_path / "e.png"), "--rerun", str(recording)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "tiny@base episode 1" in printed and f"recording: {recording} (" in printed and "kB per second of episode" in printed
    assert recording.stat().st_size > 0


def test_explain_refuses_two_sources_and_a_recording_of_another_kind(tmp_path, capsys):
    assert main(["explain", "--dataset", "x", "--steps", "y.npz"]) == 2
    assert "expected one source of states" in capsys.readouterr().err
    assert main(["explain", "--rerun", str(tmp_path / "episode.txt")]) == 2
    assert "expected a file name ending in .rrd" in capsys.readouterr().err
    assert main(["explain", "--steps", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "m.png")]) == 2
    assert "missing.npz: no such file" in capsys.readouterr().err


def test_render_draws_the_candidate_fan_and_the_demo_video_can(tmp_path, capsys):
    assert build_parser().parse_args(["demo", "--video", "demo.mp4", "--fan"]).fan
    out = tmp_path / "fan.mp4"
    assert main(["render", "--objects", "4", "--seed", "2", "--fan", "--out", str(out), "--width", "64", "--height", "48"]) == 0
    assert "video:" in capsys.readouterr().out and out.stat().st_size > 0
