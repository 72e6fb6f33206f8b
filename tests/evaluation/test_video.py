"""`dcbf render`: videos decoded back, frame by frame, from a seeded task and from a stored episode."""

import math

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

from dcbf_zoo.cli import main
from dcbf_zoo.data import open_dataset
from dcbf_zoo.evaluation.video import REJECTED, dataset_track, header_size, task_tracks, write_video
from dcbf_zoo.sim import SceneConfig

W, H = 160, 120


def decode(path) -> list[np.ndarray]:
    return [frame for frame in imageio.get_reader(path)]


def marked(frame: np.ndarray, panel: int) -> bool:
    """The panel's picture is framed in the rejection colour (its left edge, below the labels)."""
    left = frame[header_size(H)[1] * 2 + 10 : -10, panel * W + 1].astype(int)
    return bool(np.all(np.abs(left - np.array(REJECTED[:3]) * 255).max(axis=1) < 60))


@pytest.fixture(scope="module")
def tracks():
    """Do Nothing and the shipped filter on a 10-bottle task where the filter rejects moves."""
    return task_tracks(SceneConfig(n_objects=10), seed=3, barrier="bottles4-hold10-refined-s0.01")


def test_a_task_video_shows_both_controllers_every_step_and_marks_rejections(tracks, tmp_path):
    plain, filtered = tracks
    assert plain.rejected is None and filtered.n_rejected >= 1
    written = write_video(tracks, tmp_path / "task.mp4", gif=tmp_path / "task.gif", still=tmp_path / "still.png", width=W, height=H)
    frames = decode(written.mp4)
    longest = max(plain.n_frames, filtered.n_frames)
    assert written.frames == longest and len(frames) == longest
    assert frames[0].shape == (H + 2 * header_size(H)[1], 2 * W, 3)
    assert np.abs(frames[0].astype(int) - frames[len(frames) // 2].astype(int)).mean() > 0.5  # the robots moved
    first = int(np.flatnonzero(filtered.rejected)[0])
    assert marked(frames[first], panel=1) and not marked(frames[first], panel=0)
    calm = [t for t in range(len(filtered.rejected)) if not filtered.rejected[max(0, t - 6) : t + 1].any()]
    assert calm and not marked(frames[calm[0]], panel=1)
    with Image.open(written.gif) as gif:
        assert gif.n_frames == math.ceil(longest / 2) and gif.size == (2 * W, frames[0].shape[0])
    assert Image.open(written.still).size == (2 * W, frames[0].shape[0])


def test_a_stored_episode_replays_from_its_states(dataset, tmp_path):
    track = dataset_track(dataset, episode=2)
    part = open_dataset(dataset).part("base")
    rows = part.episode_rows(2)
    assert track.n_frames == rows.stop - rows.start
    np.testing.assert_array_equal(track.states, part.read("steps/sim_state")[rows])
    written = write_video([track], tmp_path / "episode.mp4", width=W, height=H)
    frames = decode(written.mp4)
    assert len(frames) == track.n_frames and frames[0].shape[1] == W
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.2
    with pytest.raises(ValueError, match="episodes 0 to 7"):
        dataset_track(dataset, episode=8)


def test_the_render_command_writes_the_file_it_names_and_refuses_others(dataset, tmp_path, capsys):
    out = tmp_path / "ep.mp4"
    args = ["render", "--dataset", str(dataset), "--episode", "1", "--width", "96", "--height", "64"]
    assert main([*args, "--out", str(out)]) == 0
    assert out.is_file() and f"video: {out}" in capsys.readouterr().out
    assert main([*args, "--out", str(tmp_path / "ep.avi")]) == 2
    assert "expected an .mp4 file name" in capsys.readouterr().err
    assert main([*args, "--width", "95", "--out", str(out)]) == 2
    assert "width=95: expected an even number" in capsys.readouterr().err


def test_a_refinement_branch_is_replayed_from_the_start_of_the_episode_it_branched_from():
    branch = dataset_track("bottles-4", 0, part="r008")
    opened = open_dataset("bottles-4")
    part = opened.part("r008")
    source = opened.parts[int(part.read("episodes/origin_part")[0])]
    origin = int(part.read("episodes/origin_step")[0])
    k = source.episode_of_row(origin)
    lead = origin - source.episode_rows(k).start - int(source.read("episodes/context")[k])
    rows = part.episode_rows(0)
    stored = rows.stop - rows.start - int(part.read("episodes/context")[0])
    assert branch.n_frames == lead + stored and lead > 10  # not the branch's own two states alone
    assert f"a branch from {source.id} episode {k} at its step {lead}" in branch.title
    np.testing.assert_array_equal(branch.states[lead], part.group["steps/sim_state"][part.episode_rows(0).start + int(part.read("episodes/context")[0])])
    np.testing.assert_array_equal(branch.states[0], source.group["steps/sim_state"][source.episode_rows(k).start + int(source.read("episodes/context")[k])])
