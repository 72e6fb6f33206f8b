"""A benchmark on object models of a library (`BenchmarkConfig.objects_from`): scenes, rows and resumption."""

from __future__ import annotations

import json

from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, benchmark_scene, job_key, row_key, run_benchmark
from dcbf_zoo.sim.families import Library

CAN = """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.033 0.06" mass="0.35"/>
</body></worldbody></mujoco>"""


def test_a_library_replaces_a_familys_kinds_and_keeps_its_layout(tmp_path):
    (tmp_path / "can.xml").write_text(CAN)
    library = Library((str(tmp_path),))
    shelf = benchmark_scene(6, 0.04, "shelf", library=library)
    assert shelf.layout == "rows" and shelf.kinds == () and shelf.objects_from == (str(tmp_path),)
    plain = benchmark_scene(6, 0.04, "bottles", library=library)
    assert plain.ee_height == 0.05, "with the default family, the household family's push height"
    assert benchmark_scene(6, 0.04, "bottles").objects_from == ()


def test_library_rows_are_their_own_and_a_rerun_resumes(tmp_path):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "can.xml").write_text(CAN)
    config = BenchmarkConfig(methods=("do_nothing",), counts=(2,), episodes=1, oracle_episodes=0, objects_from=(str(tmp_path / "models"),))
    bottles = BenchmarkConfig(methods=("do_nothing",), counts=(2,), episodes=1, oracle_episodes=0)
    assert job_key(config.jobs()[0]) != job_key(bottles.jobs()[0])
    out = tmp_path / "run"
    (row,) = run_benchmark(config, out, workers=1, progress=False)
    assert row["objects_from"] == [str(tmp_path / "models")] and row_key(row) == job_key(config.jobs()[0])
    again = run_benchmark(config, out, workers=1, progress=False)
    assert again == [json.loads((out / "results.jsonl").read_text())] and row_key(again[0]) == row_key(row)
