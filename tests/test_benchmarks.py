"""Every script under benchmarks/ runs end to end with tiny arguments (the numbers they print are
measured by running them in full; here only that they still run, and print what they promise)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pinned import exact_on_pinned_stack

from dcbf_zoo.evaluation.benchmark import recorded_versions

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py"))

TINY = {
    "baseline_rates.py": (["--seeds", "1", "--objects", "4"], "| apf | 4 |"),
    "behaviour_fingerprint.py": (
        ["{tmp}/fingerprint", "--episodes", "1", "--objects", "4", "--oracle-episodes", "0", "--small"],
        '"benchmark_rows_differing_from_committed": []',
    ),
    "committed_rates.py": (["--objects", "4", "--episodes", "3", "--methods", "do_nothing", "--workers", "1"], "committed rates inside"),
    "compare_datasets.py": (["{dataset}", "{twin}"], "parts identical"),
    "control_periods.py": (["--periods", "0.04", "--episodes", "1", "--objects", "4", "--modes", "adapted", "--workers", "1"], "| 40 ms | adapted |"),
    "data_throughput.py": (["--episodes", "2", "--repeats", "1", "--paper-episodes", "4", "--paper-steps", "50"], "5. paper scale: 784 transitions"),
    "explain_overhead.py": (["--repeats", "3", "--runs", "0"], "explain=True / plain"),
    "filter_latency.py": (["--repeats", "2"], "power-law exponent"),
    "inference_overheads.py": (["--repeats", "3"], "| onnxruntime, nearest-first |"),
    "filter_step_overhead.py": (["dcbf_zoo/runtime/filter.py", "--seeds", "1", "--steps", "5", "--repeats", "1"], "ratio of medians"),
    "frame_latency.py": (["--repeats", "2", "--objects", "10"], "| same widths, random weights |"),
    "geometry_latency.py": (["--repeats", "2", "--objects", "10"], "| same widths, random weights |"),
    "heading_physics.py": (["--objects", "4", "--episodes", "1", "--headings", "0", "45"], "agreement with the criterion: pyramidal"),
    "import_example.py": (
        ["--episodes", "3", "--hold", "2", "--tasks", "1", "--epochs", "1", "--alone", "--out", "{tmp}/example"],
        "| pantry-hold-finetuned (hold labels) | ",
    ),
    "import_speed.py": (["--steps", "2000", "--episode-steps", "50", "--repeats", "1"], "x the target of 200,000 steps/s"),
    "kilohertz_loop.py": (["--objects", "4", "--seeds", "10000", "--max-steps", "30"], "torch, every step: median"),
    "label_sensitivity.py": (["--states", "2", "--substeps", "20", "--hold", "2"], "control period 0.04 s"),
    "ray_throughput.py": (
        ["--bench-episodes", "1", "--collect-episodes", "2", "--resims", "2", "--repeats", "1", "--workers", "1"],
        "| 1,200 trajectories (4 bottles) |",
    ),  # ~50 s: it starts a fresh Ray instance for each of its Ray runs, as a command does
    "panda_lead.py": (["--leads", "0.5", "--objects", "4", "--episodes", "1", "--workers", "1"], "best lead for the Panda: 0.5"),
    "panda_vs_sphere.py": (
        ["--out", "{tmp}/pvs", "--episodes", "1", "--oracle-episodes", "0", "--objects", "4", "--workers", "1", "--model-episodes", "1",
         "--repeats", "1", "--steps", "3", "--quiet"],
        "ratio Panda / sphere",
    ),
    "read_verification.py": (["--repeats", "1"], "verified, cold cache"),
    "render_speed.py": (["--rounds", "1", "--frames", "3", "--no-video"], "| WorldRenderer.render"),
    "robustness_suite.py": (
        ["--barrier", "mixed-canonical-initial", "--episodes", "1", "--objects", "4", "--families", "mixed", "--no-user-scenes",
         "--settings", "exact", "quarter", "--out", "{tmp}/robust"],
        "| mixed-4 | 1/1 / 1/1 | 3/3 / 3/3 (+0) | exact 0, quarter 0 |",
    ),
    "sim_throughput.py": (["--repeats", "1", "--steps", "5"], "40"),
    "step_speedup.py": (["--repeats", "2", "--backends", "torch", "--before", "HEAD"], "| torch | 10 |"),
    "tipping_table.py": ([], "agreement: 36/36"),
    "user_scenes.py": (
        ["--families", "soda-cans", "--headings=+x,random", "--tasks", "1", "--objects", "3", "--max-steps", "20", "--noise", "none", "2mm", "--noise-families", "cartons"],
        "| soda-cans | 3 |",
    ),
}
"""Each script's tiny arguments and a piece of what it must print."""
TIMEOUT = {"ray_throughput.py": 900}
"""Seconds a script may take here where the default 300 is too few: ray_throughput's six runs each
start a process (and three a Ray instance); with both cores busy under the suite, on a slower CPU,
it has run past 300 s (2 min on an idle Xeon)."""
NEEDS_ONNXRUNTIME = {"inference_overheads.py"}
"""Scripts that time the onnxruntime backend and nothing else without it."""


def test_every_benchmark_script_has_tiny_arguments_here():
    assert SCRIPTS == sorted(TINY)


@pytest.mark.parametrize("script", [pytest.param(s, marks=pytest.mark.xdist_group("ray-script")) if s.startswith("ray") else s for s in SCRIPTS])
def test_the_script_runs_with_tiny_arguments(script, tmp_path, dataset):
    if script in NEEDS_ONNXRUNTIME and importlib.util.find_spec("onnxruntime") is None:
        pytest.skip('it times the onnxruntime backend: needs the onnx extra, pip install "dcbf_zoo[onnx]"')
    if script == "behaviour_fingerprint.py":  # it compares benchmark rows with the committed ones, field by field
        exact_on_pinned_stack("the behaviour fingerprint", recorded_versions(ROOT / "docs" / "benchmark"))
    twin = tmp_path / "twin"
    shutil.copytree(dataset, twin)
    arguments, expected = TINY[script]
    args = [a.format(tmp=tmp_path, dataset=dataset, twin=twin) for a in arguments]
    done = subprocess.run([sys.executable, f"benchmarks/{script}", *args], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT.get(script, 300))
    assert done.returncode == 0, done.stderr[-3000:]
    assert expected in done.stdout, done.stdout[-2000:]
