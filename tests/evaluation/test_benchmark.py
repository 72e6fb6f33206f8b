import json

import pytest

from dcbf_zoo.evaluation.benchmark import (
    BenchmarkConfig,
    Job,
    attach_to_card,
    markdown_table,
    plot_rates,
    run_benchmark,
    scene_for,
    summarise,
    wilson,
)
from dcbf_zoo.evaluation.targets import card_notes


def test_wilson_interval():
    lo, hi = wilson(9, 10)
    assert lo == pytest.approx(0.596, abs=1e-3) and hi == pytest.approx(0.982, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0


def test_scenes_keep_the_density_beyond_40_bottles():
    assert scene_for(40).area == (1.0, 1.0)
    assert scene_for(160).area == (2.0, 2.0) and scene_for(160).n_objects == 160


def test_jobs_name_their_fields_and_travel_to_workers_unchanged():
    import pickle

    config = BenchmarkConfig(methods=("do_nothing", "initial"), counts=(4, 10), episodes=2, family="mixed", robot="panda")
    jobs = config.jobs()
    assert all(isinstance(job, Job) for job in jobs) and len(jobs) == 8
    first = jobs[0]
    assert first == Job(method="do_nothing", objects=4, seed=10_000, initial=config.initial, control_period=config.control_period, family="mixed", robot="panda")
    assert pickle.loads(pickle.dumps(jobs)) == jobs and isinstance(pickle.loads(pickle.dumps(first)), Job)
    assert [(j.method, j.objects, j.seed) for j in jobs[:4]] == [("do_nothing", 4, 10_000), ("initial", 4, 10_000), ("do_nothing", 4, 10_001), ("initial", 4, 10_001)]


def test_a_small_benchmark_runs_resumes_and_summarises(tmp_path):
    config = BenchmarkConfig(methods=("do_nothing", "initial", "oracle"), counts=(4,), episodes=3, oracle_episodes=1)
    rows = run_benchmark(config, tmp_path, workers=1, progress=False)
    assert len(rows) == 3 + 3 + 1
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 7
    # the same tasks for every method
    seeds = {m: sorted(r["seed"] for r in rows if r["method"] == m) for m in ("do_nothing", "initial")}
    assert seeds["do_nothing"] == seeds["initial"] == [10_000, 10_001, 10_002]
    # a rerun finds everything done and runs nothing
    again = run_benchmark(config, tmp_path, workers=1, progress=False)
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 7 and len(again) == 7
    cells = summarise(rows, config.methods, config.counts)
    assert {c["method"] for c in cells} == set(config.methods)
    table = markdown_table(cells)
    assert "| Do Nothing | 4 | 3 |" in table and "| Oracle | 4 | 1 |" in table
    a, b = plot_rates(cells, config.methods, tmp_path)
    assert a.stat().st_size > 10_000 and b.stat().st_size > 10_000
    initial = [c for c in cells if c["method"] == "initial"]
    assert initial[0]["latency_ms"] > 0
    notes = card_notes("initial", cells)
    assert any(n.startswith("4 bottles: safe-and-reach") for n in notes)


def test_benchmark_cells_go_into_a_card(tmp_path):
    import shutil

    from huggingface_hub import ModelCard

    from dcbf_zoo.zoo import load_barrier
    from dcbf_zoo.zoo.load import default_cards_dir

    shutil.copytree(default_cards_dir() / "bottles4-initial", tmp_path / "bottles4-initial")
    cells = [{"objects": 4, "episodes": 3, "safe_and_reach": 2 / 3, "safe": 2 / 3, "final_distance": 0.01, "max_tilt_unsafe": 30.0, "stall": 0.0, "latency_ms": 1.0}]
    attach_to_card("bottles4-initial", cells, ["4 bottles: a note."], cards_dir=tmp_path)
    barrier = load_barrier("bottles4-initial", cards_dir=tmp_path)  # still loads: card and metadata agree
    assert barrier.record.benchmark[0]["objects"] == 4
    card = ModelCard.load(tmp_path / "bottles4-initial" / "README.md")
    assert any(r.metric_type == "safe_and_reach" and r.metric_value == pytest.approx(0.6667) for r in card.data.eval_results)
    assert "### Closed loop" in card.text and "4 bottles: a note." in card.text


def test_results_of_another_initial_barrier_are_not_reused():
    from dcbf_zoo.evaluation.benchmark import Job, job_key, row_key

    old = {"method": "initial", "objects": 4, "seed": 10_000}  # written before rows named their barrier
    assert row_key(old) == job_key(Job("initial", 4, 10_000, "bottles4-initial", 0.04, "bottles", "sphere"))
    assert row_key(old) != job_key(Job("initial", 4, 10_000, "bottles4-hold10-initial", 0.04, "bottles", "sphere"))
    new = {**old, "barrier": "bottles4-hold10-initial"}
    assert row_key(new) == job_key(Job("initial", 4, 10_000, "bottles4-hold10-initial", 0.04, "bottles", "sphere"))
    baseline = {"method": "apf", "objects": 4, "seed": 10_000, "barrier": None}
    assert row_key(baseline) == job_key(Job("apf", 4, 10_000, "whatever-initial", 0.04, "bottles", "sphere"))


def test_default_methods_take_the_refined_barriers_of_the_initial_one():
    from dcbf_zoo.evaluation.benchmark import default_methods

    hold = default_methods("bottles4-hold10-initial")
    assert "initial" in hold and "oracle" in hold
    assert all(m.startswith("ours:bottles4-hold10-refined") for m in hold if m.startswith("ours:"))
    one_step = default_methods("bottles4-initial")
    assert {m for m in one_step if m.startswith("ours:")} == {"ours:bottles4-refined-s0.01", "ours:bottles4-refined-s0.02"}


def test_the_trace_figure_shows_a_task_where_do_nothing_tips_and_ours_gets_through():
    from dcbf_zoo.evaluation.benchmark import telling_seed

    rows = [
        {"method": "do_nothing", "objects": 40, "seed": 1, "safe": True, "reached": True},
        {"method": "ours:x", "objects": 40, "seed": 1, "safe": True, "reached": True},
        {"method": "do_nothing", "objects": 40, "seed": 2, "safe": False, "reached": True},
        {"method": "ours:x", "objects": 40, "seed": 2, "safe": False, "reached": True},
        {"method": "do_nothing", "objects": 40, "seed": 3, "safe": False, "reached": True},
        {"method": "ours:x", "objects": 40, "seed": 3, "safe": True, "reached": True},
        {"method": "do_nothing", "objects": 4, "seed": 0, "safe": False, "reached": True},
        {"method": "ours:x", "objects": 4, "seed": 0, "safe": True, "reached": True},
    ]
    assert telling_seed(rows, ("do_nothing", "ours:x"), 40, default=99) == 3
    assert telling_seed(rows[:4], ("do_nothing", "ours:x"), 40, default=99) == 99


def test_the_benchmark_command_writes_a_fresh_run_folder_unless_given_out(tmp_path, monkeypatch, capsys):
    from dcbf_zoo.cli import main

    monkeypatch.chdir(tmp_path)  # runs/ is relative to where the command runs
    argv = ["benchmark", "--methods", "do_nothing", "--objects", "4", "--episodes", "1", "--workers", "1", "--quiet"]
    assert main(argv) == 0 and main(argv) == 0
    runs = sorted((tmp_path / "runs" / "benchmark").iterdir())
    assert len(runs) == 2  # each run its own folder: nothing read back from, or written over, another run
    for run in runs:
        assert {"results.jsonl", "results.md", "results.csv", "safe_and_reach.png"} <= {p.name for p in run.iterdir()}
    printed = capsys.readouterr().out
    assert f"results go to {runs[0].relative_to(tmp_path)}" in printed and f"wrote {runs[0].relative_to(tmp_path)}" in printed
    given = tmp_path / "given"
    assert main([*argv, "--out", str(given)]) == 0
    assert (given / "results.md").exists() and len(list((tmp_path / "runs" / "benchmark").iterdir())) == 2


def test_a_fresh_run_folder_never_reuses_an_earlier_one(tmp_path):
    from datetime import datetime, timezone

    from dcbf_zoo.evaluation.benchmark import fresh_run_folder

    now = datetime(2025, 1, 2, 3, 4, 5, tzinfo=timezone.utc)
    first = fresh_run_folder(tmp_path, now)
    assert first == tmp_path / "20250102T030405Z"
    first.mkdir()
    assert fresh_run_folder(tmp_path, now) == tmp_path / "20250102T030405Z-1"


def test_rows_of_another_control_period_are_not_reused():
    from dcbf_zoo.evaluation.benchmark import Job, job_key, row_key

    old = {"method": "do_nothing", "objects": 4, "seed": 10_000}  # written before periods were recorded: 40 ms
    assert row_key(old) == job_key(Job("do_nothing", 4, 10_000, "x", 0.04, "bottles", "sphere"))
    assert row_key(old) != job_key(Job("do_nothing", 4, 10_000, "x", 0.02, "bottles", "sphere"))
    assert row_key({**old, "control_period": 0.02}) == job_key(Job("do_nothing", 4, 10_000, "x", 0.02, "bottles", "sphere"))


def test_a_suite_runs_each_family_as_its_own_benchmark_and_sums_them_up(tmp_path):
    from dcbf_zoo.evaluation.benchmark import BenchmarkConfig
    from dcbf_zoo.evaluation.suite import cell_folder, run_suite, write_suite

    base = BenchmarkConfig(methods=("do_nothing", "ours:bottles4-hold10-refined-s0.01", "oracle"), episodes=1, oracle_episodes=1)
    plan = (("mixed", (6,)), ("shelf", (50,)))
    cells = run_suite(plan, base, tmp_path, workers=2, progress=False, log=lambda _: None)
    assert [(c["family"], c["objects"], c["method"]) for c in cells] == [
        ("mixed", 6, "do_nothing"), ("mixed", 6, "ours:bottles4-hold10-refined-s0.01"), ("mixed", 6, "oracle"),
        ("shelf", 50, "do_nothing"), ("shelf", 50, "ours:bottles4-hold10-refined-s0.01"),  # no oracle beyond 40 objects
    ]
    assert cells[3]["density"] == pytest.approx(40.0)
    rows = [json.loads(line) for line in (cell_folder(tmp_path, "shelf", (50,)) / "results.jsonl").read_text().splitlines()]
    assert {r["family"] for r in rows} == {"shelf"}
    written = write_suite(cells, tmp_path)
    assert all(p.is_file() for p in written)
    assert "| shelf | 50 | 40 | Do Nothing | 1 |" in (tmp_path / "suite.md").read_text()
    from dcbf_zoo._version import describe, stack_versions

    assert f"Made with {describe(stack_versions())}." in (tmp_path / "suite.md").read_text()
    assert json.loads((tmp_path / "versions.json").read_text()) == stack_versions()


def test_a_panda_benchmark_counts_arm_contacts_and_tracking_and_keeps_its_rows_apart(tmp_path):
    sphere = BenchmarkConfig(methods=("do_nothing",), counts=(4,), episodes=1, oracle_episodes=0)
    panda = BenchmarkConfig(methods=("do_nothing",), counts=(4,), episodes=1, oracle_episodes=0, robot="panda")
    run_benchmark(sphere, tmp_path, workers=1, progress=False)
    rows = run_benchmark(panda, tmp_path, workers=1, progress=False)
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 2  # the sphere's row is not the Panda's
    (row,) = rows
    assert row["robot"] == "panda" and row["arm_contact_steps"] == 0 and 0 < row["tracking_error_median"] < 3e-3
    cells = summarise(rows, panda.methods, panda.counts)
    assert cells[0]["arm_contact_rate"] == 0.0
    table = markdown_table(cells)
    assert "arm contacts (% of steps)" in table and "median tracking error (mm)" in table
    assert "arm contacts" not in markdown_table(summarise(run_benchmark(sphere, tmp_path, workers=1, progress=False), sphere.methods, sphere.counts))
    with pytest.raises(ValueError, match=r"robot='ur5'"):
        BenchmarkConfig(methods=("do_nothing",), robot="ur5")


def test_the_suites_perception_cell_is_the_mixed_family_seen_through_noise_and_delay(tmp_path):
    from dcbf_zoo.evaluation.benchmark import BenchmarkConfig
    from dcbf_zoo.evaluation.suite import PERCEIVED, PERCEIVED_SPEC, SUITES, cell_folder, run_suite

    assert (PERCEIVED, (40,)) in SUITES["generalisation"]
    base = BenchmarkConfig(methods=("do_nothing", "ours:mixed-canonical-initial"), episodes=1)
    cells = run_suite(((PERCEIVED, (4,)),), base, tmp_path, workers=1, progress=False, log=lambda _: None)
    assert [(c["family"], c["method"]) for c in cells] == [(PERCEIVED, "do_nothing"), (PERCEIVED, "ours:mixed-canonical-initial")]
    rows = [json.loads(line) for line in (cell_folder(tmp_path, PERCEIVED, (4,)) / "results.jsonl").read_text().splitlines()]
    assert {r["family"] for r in rows} == {"mixed"} and {r["perception"] for r in rows} == {PERCEIVED_SPEC}
