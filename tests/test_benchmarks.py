"""Every subcommand of every entry point under benchmarks/ runs end to end with tiny arguments (the
numbers they print are measured by running them in full; here only that they still run, and print
what they promise); so do the tool and the example that live beside them."""

from __future__ import annotations

import ast
import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pinned import exact_on_pinned_stack

from dcbf_zoo.evaluation.benchmark import recorded_versions

ROOT = Path(__file__).resolve().parents[1]
HELPERS = ("harness.py", "user_world.py", "user_loop.py", "household_world.py", "household_loop.py", "table_mjcf.py")
"""Modules of benchmarks/ that the entry points import: the harness, the outsiders' worlds (bottles and household
objects), their loops and the table they share."""
ENTRY_POINTS = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py") if p.name not in HELPERS)
OTHERS = ("tools/compare_datasets.py", "examples/import_example.py")
"""Scripts outside benchmarks/ that measure nothing but run here the same way."""


def subcommands(entry_point: str) -> list[str]:
    """The subcommands an entry point registers (`@suite.command("NAME", ...)`), read from its source."""
    tree = ast.parse((ROOT / "benchmarks" / entry_point).read_text())
    return sorted(
        d.args[0].value
        for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)
        for d in node.decorator_list
        if isinstance(d, ast.Call) and isinstance(d.func, ast.Attribute) and d.func.attr == "command" and d.args and isinstance(d.args[0], ast.Constant)
    )


TINY = {
    "latency.py counter": (["--episodes", "1", "--no-busy-core"], "N=400 / N=40"),
    "latency.py explain": (["--repeats", "3", "--runs", "0"], "explain=True / plain"),
    "latency.py filter": (["--repeats", "2"], "power-law exponent"),
    "latency.py frame": (["--repeats", "2", "--objects", "10"], "| same widths, random weights |"),
    "latency.py geometry": (["--repeats", "2", "--objects", "10"], "| same widths, random weights |"),
    "latency.py inference": (["--repeats", "3"], "| onnxruntime, nearest-first |"),
    "latency.py native": (["--repeats", "3", "--no-busy-core"], "| idle | N = 40, selective | torch, Python step |"),
    "latency.py kilohertz": (["--objects", "4", "--seeds", "10000", "--max-steps", "30"], "torch, every step: median"),
    "latency.py step-overhead": (["dcbf_zoo/runtime/filter.py", "--seeds", "1", "--steps", "5", "--repeats", "1"], "ratio of medians"),
    "latency.py step-speedup": (["--repeats", "2", "--backends", "torch", "--before", "HEAD"], "| torch | 10 |"),
    "physics.py headings": (["--objects", "4", "--episodes", "1", "--headings", "0", "45"], "agreement with the criterion: pyramidal"),
    "physics.py labels": (["--states", "2", "--substeps", "20", "--hold", "2"], "control period 0.04 s"),
    "physics.py tipping": ([], "agreement: 36/36"),
    "rates.py baselines": (["--seeds", "1", "--objects", "4"], "| apf | 4 |"),
    "rates.py committed": (["--objects", "4", "--episodes", "3", "--methods", "do_nothing", "--workers", "1"], "committed rates inside"),
    "rates.py counter": (["--objects", "150", "--tasks", "1", "--max-steps", "10", "--workers", "1"], "| 150 | still | 1 |"),
    "rates.py fingerprint": (
        ["{tmp}/fingerprint", "--episodes", "1", "--objects", "4", "--oracle-episodes", "0", "--small"],
        '"benchmark_rows_differing_from_committed": []',
    ),
    "rates.py household": (
        ["--tables", "groceries", "--tasks", "1", "--oracle-tasks", "0", "--objects", "3", "--max-steps", "10",
         "--controllers", "straight", "filter", "--workers", "1", "--out", "{tmp}/household"],
        "| groceries | 3–3 |",
    ),
    "rates.py panda-lead": (["--leads", "0.5", "--objects", "4", "--episodes", "1", "--workers", "1"], "best lead for the Panda: 0.5"),
    "rates.py panda-vs-sphere": (
        ["--out", "{tmp}/pvs", "--episodes", "1", "--oracle-episodes", "0", "--objects", "4", "--workers", "1", "--model-episodes", "1",
         "--repeats", "1", "--steps", "3", "--quiet"],
        "ratio Panda / sphere",
    ),
    "rates.py periods": (["--periods", "0.04", "--episodes", "1", "--objects", "4", "--modes", "adapted", "--workers", "1"], "| 40 ms | adapted |"),
    "rates.py robustness": (
        ["--barrier", "mixed-canonical-initial", "--episodes", "1", "--objects", "4", "--families", "mixed", "--no-user-scenes",
         "--settings", "exact", "quarter", "--out", "{tmp}/robust"],
        "| mixed-4 | 1/1 / 1/1 | 3/3 / 3/3 (+0) | exact 0, quarter 0 |",
    ),
    "rates.py user-scenes": (
        ["--families", "soda-cans", "--headings=+x,random", "--tasks", "1", "--objects", "3", "--max-steps", "20", "--noise", "none", "2mm", "--noise-families", "cartons"],
        "| soda-cans | 3 |",
    ),
    "throughput.py data": (["--episodes", "2", "--repeats", "1", "--paper-episodes", "4", "--paper-steps", "50"], "5. paper scale: 784 transitions"),
    "throughput.py import": (["--steps", "2000", "--episode-steps", "50", "--repeats", "1"], "x the target of 200,000 steps/s"),
    "throughput.py ray": (
        ["--bench-episodes", "1", "--collect-episodes", "2", "--resims", "2", "--repeats", "1", "--workers", "1"],
        "| 1,200 trajectories (4 bottles) |",
    ),  # ~50 s: it starts a fresh Ray instance for each of its Ray runs, as a command does
    "throughput.py read-verification": (["--repeats", "1"], "verified, cold cache"),
    "throughput.py render": (["--rounds", "1", "--frames", "3", "--no-video"], "| WorldRenderer.render"),
    "throughput.py sim": (["--repeats", "1", "--steps", "5"], "40"),
    "examples/import_example.py": (
        ["--episodes", "3", "--hold", "2", "--tasks", "1", "--epochs", "1", "--alone", "--out", "{tmp}/example"],
        "| pantry-hold-finetuned (hold labels) | ",
    ),
    "tools/compare_datasets.py": (["{dataset}", "{twin}"], "parts identical"),
}
"""Each subcommand's tiny arguments (those of the script it was before benchmarks/ was grouped) and a
piece of what it must print; keyed by "ENTRY_POINT SUBCOMMAND", or by the path of a script outside
benchmarks/."""
TIMEOUT = {"throughput.py ray": 900}
"""Seconds a subcommand may take here where the default 300 is too few: throughput's ray runs six
measurements each in a process of its own (and three of them a Ray instance); with both cores busy
under the suite, on a slower CPU, it has run past 300 s (2 min on an idle Xeon)."""
NEEDS_ONNXRUNTIME = {"latency.py inference"}
"""Subcommands that time the onnxruntime backend and nothing else without it."""
COMMANDS = sorted(f"{e} {c}" for e in ENTRY_POINTS for c in subcommands(e)) + sorted(OTHERS)


def test_every_subcommand_has_tiny_arguments_here():
    assert sorted(COMMANDS) == sorted(TINY)


def test_every_entry_point_has_subcommands_and_few_siblings():
    assert len(ENTRY_POINTS) <= 8, ENTRY_POINTS
    assert all(subcommands(e) for e in ENTRY_POINTS)


@pytest.mark.parametrize("command", [pytest.param(c, marks=pytest.mark.xdist_group("ray-script")) if c.endswith(" ray") else c for c in COMMANDS])
def test_the_subcommand_runs_with_tiny_arguments(command, tmp_path, dataset):
    if command in NEEDS_ONNXRUNTIME and importlib.util.find_spec("onnxruntime") is None:
        pytest.skip('it times the onnxruntime backend: needs the onnx extra, pip install "dcbf_zoo[onnx]"')
    if command == "rates.py fingerprint":  # it compares benchmark rows with the committed ones, field by field
        exact_on_pinned_stack("the behaviour fingerprint", recorded_versions(ROOT / "docs" / "rates" / "paper"))
    twin = tmp_path / "twin"
    shutil.copytree(dataset, twin)
    arguments, expected = TINY[command]
    args = [a.format(tmp=tmp_path, dataset=dataset, twin=twin) for a in arguments]
    script, *subcommand = command.split(" ")
    path = script if "/" in script else f"benchmarks/{script}"
    done = subprocess.run([sys.executable, path, *subcommand, *args], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT.get(command, 300))
    assert done.returncode == 0, done.stderr[-3000:]
    assert expected in done.stdout, done.stdout[-2000:]
