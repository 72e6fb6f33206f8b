"""The generalisation suite's long-counter cell (issue 34.3): listed, at headings drawn per task."""

from __future__ import annotations

import json

from dcbf_zoo.evaluation.benchmark import BenchmarkConfig
from dcbf_zoo.evaluation.suite import CELL_RUNNERS, SUITES, cell_folder, household_cell, run_suite


def test_the_generalisation_suite_lists_the_counter_at_160_and_400_objects_at_random_headings():
    plan = dict(SUITES["generalisation"])
    assert plan["counter"] == (160, 400) and CELL_RUNNERS["counter"] is household_cell
    assert plan["household"] == (10, 25) and ("mixed", (80, 160)) in SUITES["generalisation"]  # the others' cells kept


def test_a_tiny_counter_cell_runs_on_3_by_2_metres_at_a_heading_drawn_per_task(tmp_path):
    base = BenchmarkConfig(methods=("do_nothing",), episodes=2, oracle_episodes=0, seed=10_000)  # heading 0
    cells = run_suite((("counter", (150,)),), base, tmp_path, workers=2, progress=False, log=lambda _: None)
    assert [(c["family"], c["objects"], c["method"], c["episodes"]) for c in cells] == [("counter", 150, "do_nothing", 2)]
    assert cells[0]["density"] == 150 / 6.0
    rows = [json.loads(line) for line in (cell_folder(tmp_path, "counter", (150,)) / "results.jsonl").read_text().splitlines()]
    assert {r["heading"] for r in rows} == {"random"} and len({round(r["heading_deg"], 3) for r in rows}) == 2
