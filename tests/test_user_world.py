"""The outsider's world (benchmarks/user_world.py: raw MJCF written from scratch, turned tasks) and
the closed loop a user runs on it through the package's filter (benchmarks/user_loop.py).

Real MuJoCo throughout; scenes of a few objects and episodes of a few dozen control steps."""

from __future__ import annotations

import ast
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from toy_barriers import DiscBarrier

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
from user_loop import USER_CELL, _Scene, run_task, run_user_scenes, run_user_task, summarise, task_heading, user_cell  # noqa: E402
from user_world import FAMILIES, UserTask, make_task, task_mjcf, turned  # noqa: E402

from dcbf_zoo.evaluation.suite import suite_table
from dcbf_zoo.sim.heading import FULL_CIRCLE, episode_heading, rotation
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.runtime.mujoco_filter import object_geometry
from dcbf_zoo.zoo.load import load_barrier


def small(name: str, n: int = 3):
    """A family's scene with only `n` objects (the same kinds, sizes, area and pusher)."""
    return replace(FAMILIES[name], n_objects=n)


def one_bottle(offset: float, heading: float = 0.0) -> UserTask:
    """One thin tall bottle (r 3.5 cm, h 28 cm, mu 0.6) `offset` m to the side of a straight
    30 cm path along +x, the whole task turned to `heading`."""
    fam = replace(FAMILIES["thin-tall-bottles"], n_objects=1)
    c = np.array(fam.centre)
    task = UserTask(
        fam, 7, 0.0, ("cylinder",), np.array([[0.035, 0.035, 0.28]]), np.array([0.7]), np.array([0.6]),
        np.array([c + [0.0, offset]]), np.zeros(1), c + [-0.15, 0.0], c + [0.15, 0.0], c,
    )
    return turned(task, heading)


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_every_family_compiles_and_stands_upright(name):
    task = make_task(name, 50_000, heading=task_heading("random", 50_000))
    scene = _Scene(task)
    assert scene.model.nbody == task.n_objects + 2  # world, pusher, item0..
    scene.settle()
    for _ in range(10):  # 0.4 s at rest after settling
        scene.move(np.zeros(2))
    assert np.max(scene.tilts_deg()) < 1.0
    resting = scene.data.xpos[scene.items, 2] - task.size[:, 2] / 2  # each origin at mid-height
    assert np.max(np.abs(resting)) < 2e-3
    # what MujocoSafetyFilter reads of their geometry is each object's real size
    sizes, _ = object_geometry(scene.model, scene.items)
    round_ = np.array(task.shape) != "box"
    np.testing.assert_allclose(sizes[:, 1], task.size[:, 2], atol=1e-9)
    np.testing.assert_allclose(sizes[round_, 0], task.size[round_, 0], atol=1e-9)
    np.testing.assert_allclose(sizes[~round_, 0], task.size[~round_, :2].max(axis=1), atol=1e-9)


def test_wine_bottles_are_two_geoms_and_cartons_boxes():
    wine, cartons = _Scene(make_task(small("wine-cluster"), 1)), _Scene(make_task(small("cartons"), 1))
    assert all(np.sum(wine.model.geom_bodyid == b) == 2 for b in wine.items)
    assert set(cartons.model.geom_type[np.isin(cartons.model.geom_bodyid, cartons.items)]) == {int(mujoco.mjtGeom.mjGEOM_BOX)}


@pytest.mark.parametrize("heading", [90.0, 45.0, 180.0, -33.3])
def test_turning_a_task_turns_its_objects_start_and_goal(heading):
    base, task = make_task("cartons", 50_003), make_task("cartons", 50_003, heading)
    turn, c = rotation(math.radians(heading)), base.centre
    np.testing.assert_allclose(task.positions, (base.positions - c) @ turn.T + c, atol=1e-9)
    np.testing.assert_allclose(task.start, (base.start - c) @ turn.T + c, atol=1e-9)
    np.testing.assert_allclose(task.goal, (base.goal - c) @ turn.T + c, atol=1e-9)
    np.testing.assert_allclose(task.yaw, base.yaw + np.radians(heading), atol=1e-9)
    assert task.heading_deg == pytest.approx(heading)
    # and the MJCF places every body where the task says
    model = mujoco.MjModel.from_xml_string(task_mjcf(task))
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"item{i}") for i in range(task.n_objects)]
    np.testing.assert_allclose(model.body_pos[ids, :2], task.positions, atol=1e-9)
    pusher = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pusher")
    np.testing.assert_allclose(model.body_pos[pusher, :2], task.start, atol=1e-9)


def test_heading_zero_travels_along_x_and_random_is_drawn_from_the_seed():
    task = make_task("four-sizes", 50_001)
    travel = task.goal - task.start
    assert travel[0] > 1.0 and abs(travel[1]) < 0.6 * FAMILIES["four-sizes"].area[1]
    drawn = task_heading("random", 50_001)  # the runner's: the package's heading of the seed, in degrees
    assert drawn == task_heading("random", 50_001) != task_heading("random", 50_002) and -180 <= drawn < 180
    assert drawn == math.degrees(episode_heading(FULL_CIRCLE, 50_001))
    assert task_heading("+y", 50_001) == task_heading(90.0, 50_002) == 90.0  # a fixed heading whatever the seed
    with pytest.raises(ValueError, match="heading"):
        make_task("four-sizes", 1, "north")
    with pytest.raises(ValueError, match="heading"):
        make_task("four-sizes", 1, "random")  # the writer draws nothing: it takes degrees
    with pytest.raises(ValueError, match="expected one of"):
        make_task("marbles", 1)


def test_do_nothing_tips_a_tall_bottle_on_its_path_and_not_one_beside_it():
    hit = run_task(None, one_bottle(0.0, heading=120.0), max_steps=60)
    assert not hit["safe"] and hit["tipped"] == 1 and hit["max_tilt_deg"] >= SAFETY_THRESHOLD_DEG and hit["reached"]
    missed = run_task(None, one_bottle(0.2, heading=120.0), max_steps=60)
    assert missed["safe"] and missed["reached"] and missed["max_tilt_deg"] < 1.0
    assert missed["nominal_kept"] == missed["steps"] and missed["fallbacks"] == 0


@pytest.fixture(scope="module")
def mixed_refined():
    return load_barrier("mixed-refined")


def test_the_runner_is_reproducible(mixed_refined):
    family = small("thin-tall-bottles", 4)
    first = run_user_task(mixed_refined, family, 50_002, heading="random", max_steps=25)
    assert first == run_user_task(mixed_refined, family, 50_002, heading="random", max_steps=25)
    assert first["steps"] == 25 and first["heading"] == "random" and first["heading_deg"] == pytest.approx(task_heading("random", 50_002) % 360)
    (row,) = run_user_scenes("mixed-refined", [family], ["random"], [50_002], max_steps=25)
    assert row == {**first, "barrier": "mixed-refined"}
    one = run_user_scenes(None, [family, small("cartons")], [0.0, "random"], [50_000, 50_001], max_steps=20)
    assert [(r["family"], r["heading"], r["seed"], r["barrier"]) for r in one[:3]] == [
        ("thin-tall-bottles", 0.0, 50_000, "do-nothing"), ("thin-tall-bottles", 0.0, 50_001, "do-nothing"), ("thin-tall-bottles", "random", 50_000, "do-nothing")
    ]
    assert run_user_scenes(None, [family, small("cartons")], [0.0, "random"], [50_000, 50_001], max_steps=20, workers=2) == one
    cells = summarise(one)  # a cell per family and heading, in the suite's schema
    assert [(c["family"], c["heading"], c["episodes"], c["method"]) for c in cells] == [
        ("thin-tall-bottles", 0.0, 2, "do_nothing"), ("thin-tall-bottles", "random", 2, "do_nothing"), ("cartons", 0.0, 2, "do_nothing"), ("cartons", "random", 2, "do_nothing")
    ]
    assert "| cartons | 3 |" in suite_table(cells)


class Phantom:
    """A perception stand-in that sees every object at `at`, tilted 0.5 rad, and keeps what it was shown."""

    def __init__(self, at: np.ndarray) -> None:
        self.at, self.shown = at, []

    def observe(self, observation):
        self.shown.append(observation["objects"].copy())
        seen = observation["objects"].copy()
        seen[:, :2], seen[:, 3] = self.at, 0.5
        return {**observation, "objects": seen}


def test_perception_changes_what_the_filter_reads_not_the_judgement():
    task = one_bottle(0.25)  # well clear of the path: nothing in the way
    barrier = DiscBarrier(clearance=0.08, history=4)
    clear = run_task(barrier, task, max_steps=40)
    assert clear["reached"] and clear["fallbacks"] == 0 and clear["nominal_kept"] == clear["steps"]
    phantom = Phantom(at=(task.start + task.goal) / 2)  # seen standing on the path, leaning
    seen = run_task(barrier, task, perception=phantom, max_steps=40)
    assert seen["nominal_kept"] < seen["steps"] and seen["final_distance"] > clear["final_distance"] + 0.05  # held up by the phantom
    assert seen["safe"] and seen["max_tilt_deg"] < 1.0 and seen["tipped"] == 0  # the truth: nothing leant
    shown = np.array(phantom.shown)  # the perception was shown the true states
    assert len(shown) == seen["steps"]
    np.testing.assert_allclose(shown[:, 0, :2], np.broadcast_to(task.positions[0], (len(shown), 2)), atol=1e-3)
    assert np.max(shown[:, 0, 3]) < np.radians(1.0)


def _imports(name: str) -> set[str]:
    tree = ast.parse((BENCHMARKS / name).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    return imported | {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}


def test_the_writer_imports_nothing_of_the_package_and_stays_small():
    assert _imports("user_world.py") == {"__future__", "math", "dataclasses", "numpy", "table_mjcf"}
    assert _imports("table_mjcf.py") == {"__future__", "math"}  # the table it shares with household_world.py
    assert len((BENCHMARKS / "user_world.py").read_text().splitlines()) <= 250
    assert len((BENCHMARKS / "table_mjcf.py").read_text().splitlines()) <= 50


def test_the_user_cell_runs_every_family_with_the_published_barriers_only(tmp_path):
    cells = user_cell(("do_nothing", "oracle"), "random", [50_000], tmp_path / USER_CELL, workers=2, progress=False)
    assert [c["family"] for c in cells] == [f"user:{family}" for family in FAMILIES]  # the oracle needs our world: left out
    assert {c["method"] for c in cells} == {"do_nothing"} and {c["heading"] for c in cells} == {"random"}
    rows = [json.loads(line) for line in (tmp_path / USER_CELL / "rows.jsonl").read_text().splitlines()]
    assert {r["seed"] for r in rows} == {50_000}
    assert "| user:cartons |" in (tmp_path / USER_CELL / "cells.md").read_text()
