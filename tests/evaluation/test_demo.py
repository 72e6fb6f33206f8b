import numpy as np

from dcbf_zoo.evaluation.demo import format_table, plot_demo, run_demo
from dcbf_zoo.evaluation.plots import touched_objects
from dcbf_zoo.sim import SceneConfig


def test_demo_runs_every_controller_and_draws_a_png(tmp_path):
    cfg = SceneConfig(n_objects=8)
    rows = run_demo(cfg, seed=3)
    assert [r.name for r in rows] == ["do_nothing", "backstep", "apf", "dcbf"]
    table = format_table(rows)
    assert table.count("\n") == 5 and "| Do Nothing |" in table and "| APF |" in table and "| DCBF filter |" in table
    out = plot_demo(rows, cfg, tmp_path / "pics" / "demo.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_touched_objects_are_the_ones_that_moved_or_tilted():
    cfg = SceneConfig(n_objects=10)
    rows = run_demo(cfg, seed=3, controllers=("do_nothing",))
    record = rows[0].record
    touched = touched_objects(record)
    moved = np.linalg.norm(record.objects[-1, :, :2] - record.objects[0, :, :2], axis=1)
    untouched = np.setdiff1d(np.arange(10), touched)
    assert len(touched) >= 1
    assert np.all(moved[untouched] <= 0.005)


def test_the_demo_runs_on_the_panda_and_reports_the_arm(tmp_path):
    cfg = SceneConfig(n_objects=4)
    rows = run_demo(cfg, seed=3, controllers=("do_nothing",), robot="panda")
    assert rows[0].result.reached and rows[0].robot == "panda"
    assert "arm contacts (steps)" in format_table(rows)
    assert plot_demo(rows, cfg, tmp_path / "panda.png").read_bytes()[:4] == b"\x89PNG"


def test_the_readmes_demo_figures_are_what_make_demo_gives_on_the_pinned_stack():
    from pinned import exact_on_pinned_stack

    exact_on_pinned_stack("the README's demo figures (`make demo`: 40 bottles, seed 3)")
    rows = {r.name: r.result for r in run_demo(SceneConfig(n_objects=40), seed=3, controllers=("do_nothing", "backstep", "apf", "dcbf"))}
    straight = rows["do_nothing"]
    tipped = np.asarray(straight.max_tilt_deg) >= 15.0
    # "Do Nothing reaches the goal but tips three bottles (one falls, 92.1°)"
    assert straight.reached and tipped.sum() == 3 and round(float(np.max(straight.max_tilt_deg)), 1) == 92.1
    # "Back-stepping tips two and never gets through; APF is safe but freezes near the start"
    assert (np.asarray(rows["backstep"].max_tilt_deg) >= 15.0).sum() == 2 and not rows["backstep"].reached
    assert rows["apf"].safe and not rows["apf"].reached
    # "the learned filter ... reaches the goal (1.6 cm) with no bottle past 4.2°"
    learned = rows["dcbf"]
    assert learned.reached and learned.safe and round(learned.final_distance * 100, 1) == 1.6
    assert round(float(np.max(learned.max_tilt_deg)), 1) == 4.2
