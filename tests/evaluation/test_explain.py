"""`dcbf explain`'s story of an episode: frozen spells, fallbacks and tips named, pictures and a
recording written, recorded steps read back, on real MuJoCo scenes of four bottles."""

import math

import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo.data import open_dataset
from dcbf_zoo.evaluation.explain import ExplainConfig, format_summary, replay, story_of_dataset, story_of_task, summarise
from dcbf_zoo.evaluation.explain_plot import b_colours, plot_step_map, plot_story
from dcbf_zoo.evaluation.recorded_steps import RecordedSteps, RecordedStepsError, read_recorded, write_recorded
from dcbf_zoo.sim import SceneConfig

SCENE = SceneConfig(n_objects=4, area=(0.6, 0.6))
SEED = 2
"""Going straight on this task pushes bottle 2 over (it tips in Do Nothing's episode)."""
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def frozen():
    """A disc barrier 15 cm wide of every bottle: the robot comes to a stand in front of bottle 2."""
    return story_of_task(DiscBarrier(clearance=0.15), SCENE, SEED)


@pytest.fixture(scope="module")
def tipped():
    """A disc barrier that calls everything safe: Do Nothing behind it tips bottle 2."""
    return story_of_task(DiscBarrier(clearance=-1.0), SCENE, SEED)


def test_a_robot_that_must_stand_still_is_named_in_a_frozen_spell(frozen):
    summary = summarise(frozen)
    (spell,) = summary.spells
    assert spell.binding == 2 and spell.length >= 20 and spell.start + spell.length == frozen.steps  # to the end: it stalled there
    assert spell.binding_distance == pytest.approx(0.15, abs=0.005)  # held at the disc's edge
    assert 0 < spell.shortfall < 0.01  # every move onward would cross into the disc, by under a step
    np.testing.assert_allclose(frozen.chosen[spell.start : spell.start + spell.length], 0.0, atol=1e-12)
    text = format_summary(summary)
    assert "frozen spells" in text and f"1. steps {spell.start}-{frozen.steps - 1}" in text and "bound by object 2" in text
    assert "below the margin 0" in text and "tips (tilt reached 15°): 0" in text and not summary.tips


def test_a_tip_is_named_with_the_decisions_before_it(tipped):
    summary = summarise(tipped, ExplainConfig(steps_before_tip=5))
    (tip,) = summary.tips
    assert tip.obj == 2 and math.degrees(tipped.objects[tip.state, 2, 3]) >= 15 > math.degrees(tipped.objects[tip.state - 1, 2, 3])
    assert [row["step"] for row in tip.before] == list(range(tip.state - 5, tip.state))
    assert all(row["filter"] == "kept" and row["object_b"] is not None and row["binding"] == 2 for row in tip.before)
    assert not summary.spells and not summary.fallbacks
    text = format_summary(summary)
    assert f"object 2 at state {tip.state}" in text and "| step | filter | B nominal | B chosen | binding | B of object 2 |" in text
    assert "outcome: reached, UNSAFE" in text


def test_the_story_plot_and_the_value_map_at_a_step_are_written(frozen, tmp_path):
    summary = summarise(frozen)
    out = plot_story(summary, tmp_path / "story.png")
    assert out.read_bytes()[:8] == PNG
    step = summary.spells[0].start
    picture = plot_step_map(frozen, DiscBarrier(clearance=0.15), step, tmp_path / "map.png", grid=21)
    assert picture.read_bytes()[:8] == PNG
    with pytest.raises(ValueError, match="steps 0 to"):
        plot_step_map(frozen, DiscBarrier(), frozen.steps, tmp_path / "late.png")


def test_b_colours_run_from_red_below_the_margin_to_green_above():
    red, yellow, green = b_colours(np.array([-1.0, 0.1, 1.0]), margin=0.1)
    assert red[0] > 0.8 > red[1] and yellow[0] > 0.9 and yellow[1] > 0.7 and green[1] > 0.6 > green[0]


def test_replaying_a_closed_loop_episode_gives_back_its_decisions(frozen):
    """The filter is a function of what it sees: asked again at the recorded states, it chooses the same moves."""
    steps = RecordedSteps(robot=frozen.robot[:-1], nominal=frozen.nominal, objects=frozen.objects[:-1], control_period=frozen.period)
    again = replay(DiscBarrier(clearance=0.15), steps, "again")
    np.testing.assert_allclose(again.chosen, frozen.chosen, atol=1e-12)
    assert [s.start for s in summarise(again).spells] == [s.start for s in summarise(frozen).spells]


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_recorded_steps_round_trip(frozen, tmp_path, suffix):
    steps = RecordedSteps(
        robot=frozen.robot, nominal=np.vstack([frozen.nominal, [[0.0, 0.0]]]), objects=frozen.objects,
        time=np.arange(len(frozen.robot)) * 0.04 + 1.5, sizes=frozen.sizes, push_height=0.12,
    )
    back = read_recorded(write_recorded(tmp_path / f"steps{suffix}", steps))
    for name in ("robot", "nominal", "objects", "time", "sizes"):
        np.testing.assert_array_equal(getattr(back, name), getattr(steps, name))
    assert back.push_height == 0.12 and back.period == pytest.approx(0.04)


def test_a_recording_without_times_or_sizes_reads_and_bad_ones_are_named(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("robot_x,robot_y,nominal_x,nominal_y,obj0_x,obj0_y,obj0_z,obj0_tilt\n0,0,0.01,0,0.3,0,0.1,0\n0.01,0,0.01,0,0.3,0,0.1,0\n")
    steps = read_recorded(path)
    assert steps.time is None and steps.sizes is None and steps.objects.shape == (2, 1, 4) and steps.period == 0.04
    np.savez(tmp_path / "bad.npz", robot=np.zeros((3, 2)), nominal=np.zeros((3, 2)), objects=np.zeros((3, 2, 3)))
    with pytest.raises(RecordedStepsError, match=r"bad.npz: objects has shape \(3, 2, 3\); expected \(3, any, 4\)"):
        read_recorded(tmp_path / "bad.npz")
    (tmp_path / "odd.csv").write_text("robot_x,robot_y,nominal_x,nominal_y,speed\n0,0,0,0,1\n")
    with pytest.raises(RecordedStepsError, match="unknown column 'speed'"):
        read_recorded(tmp_path / "odd.csv")
    with pytest.raises(RecordedStepsError, match="time must increase"):
        RecordedSteps(robot=np.zeros((2, 2)), nominal=np.zeros((2, 2)), objects=np.zeros((2, 0, 4)), time=[1.0, 1.0])


def test_a_stored_dataset_episode_is_replayed_with_its_policys_moves(dataset):
    story = story_of_dataset(DiscBarrier(clearance=0.1), dataset, episode=1)
    part = open_dataset(dataset).part("base")
    rows = part.episode_rows(1)
    assert story.steps == rows.stop - rows.start and not story.closed_loop
    np.testing.assert_array_equal(story.nominal, part.actions(rows))
    assert story.scene["states"].shape[0] == story.steps and "episode 1" in story.title
    assert "replayed" in format_summary(summarise(story))
    with pytest.raises(ValueError, match="episodes 0 to"):
        story_of_dataset(DiscBarrier(), dataset, episode=99)


def test_the_episode_is_written_as_a_rerun_recording_that_reads_back(frozen, tmp_path):
    pytest.importorskip("rerun", reason='rerun-sdk is the optional viewer extra: pip install "dcbf_zoo[viewer]"')
    from rerun.chunk import RrdReader

    from dcbf_zoo.evaluation.rerun_view import APPLICATION, write_recording

    summary = summarise(frozen)
    size = write_recording(summary, tmp_path / "episode.rrd")
    assert size == (tmp_path / "episode.rrd").stat().st_size > 0
    chunks = list(RrdReader(tmp_path / "episode.rrd").stream())
    entities = {c.entity_path for c in chunks}
    assert {"/world/objects", "/world/robot", "/world/fan", "/world/binding", "/b/nominal", "/b/chosen", "/b/margin", "/events"} <= entities
    assert sum(c.num_rows for c in chunks if c.entity_path == "/world/objects") == len(frozen.objects)
    (chosen,) = [c.to_record_batch() for c in chunks if c.entity_path == "/b/chosen"]
    values = np.array([row[0] for row in chosen.column("Scalars:scalars").to_pylist()])
    b = frozen.column("b_global")
    np.testing.assert_allclose(values, np.where(np.isfinite(b), b, np.nan), rtol=1e-6)  # no object evaluated: a gap in the curve
    # what the module promises of the file as a whole: the viewer opens it under the story's name,
    # on the episode's two timelines alone (when it was written says nothing of the episode)
    (entry,) = RrdReader(tmp_path / "episode.rrd").recordings()
    assert (entry.application_id, entry.recording_id) == (APPLICATION, frozen.title)
    timelines = set().union(*(c.timeline_names for c in chunks if not c.is_static))
    assert timelines == {"step", "time"}
    (events,) = [c for c in chunks if c.entity_path == "/events"]
    assert events.num_rows == len(summary.spells) + len(summary.fallbacks) + len(summary.tips)


def test_the_video_draws_the_candidate_fan_and_outlines_the_binding_object(frozen):
    from dataclasses import replace

    from dcbf_zoo.evaluation.video import frames, story_track

    track = story_track(frozen)
    step = summarise(frozen).spells[0].start + 2
    plain = replace(track, explained=None)
    with_fan, without = (next(f for t, f in enumerate(frames([tr], 160, 120)) if t == step).astype(int) for tr in (track, plain))
    yellow = lambda frame: int(np.sum((frame[..., 0] > 200) & (frame[..., 1] > 170) & (frame[..., 2] < 80)))  # noqa: E731
    assert np.abs(with_fan - without).sum(axis=2).astype(bool).sum() > 50  # the fan's arrows
    assert yellow(with_fan) > yellow(without) + 5  # the ring about bottle 2


def test_the_summary_names_the_objects_moving_beyond_reach(tmp_path):
    """A bottle sliding on its own 2 m away is not asked about: the summary says so, by index, and the
    step map edges it apart (`runtime.reach`)."""
    steps = 12
    objects = np.zeros((steps, 2, 4))
    objects[:, 0] = [0.2, 0.0, 0.1, 0.0]  # near the robot, at rest
    objects[:, 1, 0], objects[:, 1, 1], objects[:, 1, 2] = 2.0 - 0.003 * np.arange(steps), 0.5, 0.1  # sliding on its own
    recorded = RecordedSteps(robot=np.zeros((steps, 2)), nominal=np.tile([0.01, 0.0], (steps, 1)), objects=objects, control_period=0.04)
    story = replay(DiscBarrier(clearance=0.1), recorded, "a sliding bottle")
    assert all(info["out_of_reach"].tolist() == [1] for info in story.infos)
    assert [info["out_of_reach_moving"].tolist() for info in story.infos] == [[]] + [[1]] * (steps - 1)  # moving from its second state
    text = format_summary(summarise(story))
    assert "1.0 out of reach per step, not asked about, moving beyond reach: object 1 (11 steps)" in text
    assert plot_step_map(story, DiscBarrier(clearance=0.1), steps - 1, tmp_path / "map.png", grid=11).read_bytes()[:8] == PNG
