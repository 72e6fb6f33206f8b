"""`dcbf benchmark --heading DEG|random` and `--perception SPEC`: every method on turned tasks, the
learned filters on perceived states, both recorded in every row and never mixed in one folder."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, Job, SettingsMismatch, job_key, row_key, run_benchmark
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, scene_filter
from dcbf_zoo.evaluation.suite import run_suite, write_suite
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import SceneConfig
from dcbf_zoo.sim.heading import episode_heading, FULL_CIRCLE


def test_every_method_runs_the_same_turned_task_and_rows_say_so(tmp_path):
    config = BenchmarkConfig(methods=("do_nothing", "backstep", "apf", "oracle"), counts=(4,), episodes=2, oracle_episodes=1, heading="random")
    rows = run_benchmark(config, tmp_path, workers=1, progress=False)
    assert len(rows) == 3 * 2 + 1 and all(r["heading"] == "random" for r in rows)
    for r in rows:  # the heading of the task's seed, the same whichever method ran it
        assert r["heading_deg"] == pytest.approx(math.degrees(episode_heading(FULL_CIRCLE, r["seed"])))
    assert len({r["heading_deg"] for r in rows}) == 2


def test_a_fixed_heading_is_recorded_and_heading_0_rows_read_as_before():
    assert BenchmarkConfig(methods=("apf",), heading="90").heading == 90.0
    old = {"method": "apf", "objects": 4, "seed": 10_000}  # a row written before headings existed
    job = Job("apf", 4, 10_000, "x", 0.04, "bottles", "sphere")
    assert row_key(old) == job_key(job) == row_key({**old, "heading": 0.0, "perception": None})
    assert row_key(old) != job_key(job._replace(heading=90.0)) and row_key(old) != job_key(job._replace(heading="random"))
    for bad in ("abc", 400, "nan"):
        with pytest.raises(ValueError, match="heading .* expected degrees in \\[-360, 360\\] or 'random'"):
            BenchmarkConfig(methods=("apf",), heading=bad)
    with pytest.raises(ValueError, match="only the sphere pushes turned tasks"):
        BenchmarkConfig(methods=("apf",), heading=30, robot="panda")


def test_a_run_folder_refuses_rows_of_another_heading_or_perception(tmp_path):
    straight = BenchmarkConfig(methods=("do_nothing",), counts=(4,), episodes=1)
    run_benchmark(straight, tmp_path, workers=1, progress=False)
    lines = (tmp_path / "results.jsonl").read_text()
    for other in ({"heading": 90}, {"perception": "noise=0.01"}, {"friction_cone": "elliptic"}):
        with pytest.raises(SettingsMismatch, match=r"ran at heading 0.0, perception none \(exact states\), the pyramidal friction cone; .* give a new --out"):
            run_benchmark(BenchmarkConfig(methods=("do_nothing",), counts=(4,), episodes=1, **other), tmp_path, workers=1, progress=False)
    assert (tmp_path / "results.jsonl").read_text() == lines  # nothing added


class ShiftedAway:
    """A stand-in perception model: every object reported 10 m off along x (what a badly
    calibrated camera would say), and its resets counted."""

    def __init__(self) -> None:
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def observe(self, observation: dict) -> dict:
        objects = np.array(observation["objects"], dtype=np.float64)
        objects[:, 0] += 10.0
        return {**observation, "objects": objects}


def test_the_filter_reads_the_perceived_objects_while_the_world_stays_true():
    config = SceneConfig(n_objects=4, area=(0.36, 0.36), table_margin=0.06)
    seed = 6  # going straight tips two bottles over
    plain, plain_record = run_episode(config, seed, DoNothing(config.max_step), record_states=False)
    guarded = filtered_nominal(scene_filter(DiscBarrier(clearance=0.08), config), config)
    careful, _ = run_episode(config, seed, guarded, record_states=False)
    perception = ShiftedAway()
    fooled = filtered_nominal(scene_filter(DiscBarrier(clearance=0.08), config), config, perception=perception)
    blind, blind_record = run_episode(config, seed, fooled, record_states=False)
    assert not plain.safe and careful.safe  # the filter keeps clear of the bottles it sees where they are
    assert perception.resets == 1  # an episode's start
    # told the bottles are far away, it lets the nominal through; the world and its judgement are the simulator's
    np.testing.assert_allclose(blind_record.actions, plain_record.actions, atol=1e-12)  # the nominal, through the filter's arithmetic
    assert not blind.safe and np.array_equal(blind.max_tilt_deg >= 15, plain.max_tilt_deg >= 15)


def test_a_perception_spec_reaches_the_learned_filters_and_the_rows(tmp_path):
    config = BenchmarkConfig(methods=("do_nothing", "initial"), counts=(4,), episodes=1, perception="noise=0.005,delay=1")
    rows = run_benchmark(config, tmp_path, workers=1, progress=False)
    assert {r["perception"] for r in rows} == {"noise=0.005,delay=1"}


def test_the_suite_runs_its_cells_at_random_headings(tmp_path):
    base = BenchmarkConfig(methods=("do_nothing",), episodes=1, heading="random")
    cells = run_suite((("bottles", (4,)), ("short-jars", (4,))), base, tmp_path, workers=1, progress=False, log=lambda _: None)
    assert [c["family"] for c in cells] == ["bottles", "short-jars"]
    for folder in ("bottles-4", "short-jars-4"):
        rows = [json.loads(line) for line in (tmp_path / folder / "results.jsonl").read_text().splitlines()]
        assert rows and all(r["heading"] == "random" and r["heading_deg"] != 0.0 for r in rows)
    write_suite(cells, tmp_path, base)
    assert (tmp_path / "suite.md").read_text().startswith("Every task at a heading drawn from its seed")


def test_the_benchmark_command_takes_a_heading_and_refuses_a_bad_one(tmp_path, capsys):
    from dcbf_zoo.cli import main

    argv = ["benchmark", "--methods", "do_nothing", "--objects", "4", "--episodes", "1", "--workers", "1", "--quiet", "--out", str(tmp_path)]
    assert main([*argv, "--heading", "random"]) == 0
    rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [r["heading"] for r in rows] == ["random"] and "heading drawn from its seed" in (tmp_path / "results.md").read_text()
    capsys.readouterr()
    for bad in ("abc", "400", "-361"):
        assert main([*argv, "--heading", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"dcbf benchmark: error: argument --heading: got {bad!r}; expected degrees in [-360, 360] or random"
    assert main([*argv, "--heading", "90"]) == 2  # this folder's rows ran at random headings
    assert "ran at heading random" in capsys.readouterr().err


def test_a_turned_or_perceived_benchmark_never_writes_the_cards(tmp_path, capsys):
    from dcbf_zoo.cli import main

    argv = ["benchmark", "--methods", "initial", "--objects", "4", "--episodes", "1", "--out", str(tmp_path / "b"), "--update-cards"]
    for extra in (["--heading", "random"], ["--perception", "noise=0.005"], ["--friction-cone", "elliptic"]):
        assert main([*argv, *extra]) == 2
        assert "the cards report the benchmark along +x, on exact states and the pyramidal cone" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_a_benchmark_perception_gives_every_episode_the_noise_of_its_seed():
    from dcbf_zoo.evaluation.closed_loop import make_perception

    observation = {"robot": np.zeros(2), "goal": np.ones(2), "objects": np.tile([0.1, 0.2, 0.1, 0.0], (5, 1))}
    perception = make_perception("noise=0.01,tilt=2,dropout=0.3", seed=11)
    first = [perception.observe(observation)["objects"] for _ in range(6)]
    perception.reset()  # the next episode (or the next method on this task)
    again = [perception.observe(observation)["objects"] for _ in range(6)]
    other = make_perception("noise=0.01,tilt=2,dropout=0.3", seed=12).observe(observation)["objects"]
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(first, again))
    assert not np.array_equal(first[0], other, equal_nan=True)
