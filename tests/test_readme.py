"""The README runs as pasted: every Python block, and every shell block marked quick, in a fresh
folder outside the repository; and the numbers it quotes are those of the committed results it
names (the benchmark, the control-period runs, the cards, the dataset's manifest).

A block may be preceded by an HTML comment the test reads:
  `<!-- test: small "A" -> "B" -->`  run the Python block with each A replaced by B (smaller inputs);
  `<!-- test: quick -->`             run every line of the shell block (continuations joined).
Shell blocks without it (collection, training, full benchmarks) are not run here.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCK = re.compile(r"(?:<!--\s*test:(?P<marker>[^>]*?)\s*-->\s*\n)?```(?P<lang>[a-z]*)\n(?P<body>.*?)^```", re.S | re.M)
SUBSTITUTION = re.compile(r'"([^"]+)"\s*->\s*"([^"]*)"')
LINKED = ("datasets", "cards", "docs", "recipes", "benchmarks")
"""Repository folders the snippets name by relative path, linked into the folder they run in."""


def blocks(lang: str) -> list[tuple[str, str]]:
    """(marker, body) of every fenced block of a language, in order."""
    return [((m["marker"] or "").strip(), m["body"]) for m in BLOCK.finditer(README) if m["lang"] == lang]


def prepared(marker: str, body: str) -> str:
    if marker.startswith("small"):
        pairs = SUBSTITUTION.findall(marker)
        assert pairs, f"a 'small' marker names no substitution: {marker!r}"
        for old, new in pairs:
            assert old in body, f"{old!r} is not in the block it is to shrink"
            body = body.replace(old, new)
    return body


@pytest.fixture
def workdir(tmp_path):
    """A folder outside the repository, its relative paths linked back; the user's zoo and the
    verification cache empty."""
    for name in LINKED:
        (tmp_path / name).symlink_to(ROOT / name)
    environment = dict(os.environ)
    environment.update(
        XDG_DATA_HOME=str(tmp_path / ".xdg"),
        DCBF_ZOO_CACHE=str(tmp_path / ".cache"),
        PATH=f"{Path(sys.executable).parent}{os.pathsep}{environment.get('PATH', '')}",
        PYTHONUNBUFFERED="1",
    )
    environment.pop("DCBF_ZOO_CARDS", None)
    environment.pop("DCBF_ZOO_DATASETS", None)
    return tmp_path, environment


RUNNER = """
import sys, traceback
blocks = {blocks!r}
for number, code in enumerate(blocks, 1):
    try:
        exec(compile(code, f"README python block {{number}}", "exec"), {{"__name__": "__main__"}})
    except BaseException:
        print(f"README python block {{number}} failed:\\n{{code}}", file=sys.stderr)
        traceback.print_exc()
        sys.exit(1)
    print(f"block {{number}} ran", flush=True)
"""


def test_every_python_block_runs(workdir):
    folder, environment = workdir
    python = [prepared(marker, body) for marker, body in blocks("python")]
    assert len(python) >= 6
    # one interpreter for them all (imports once), each block in namespace of its own
    done = subprocess.run(
        [sys.executable, "-c", RUNNER.format(blocks=python)], cwd=folder, env=environment, capture_output=True, text=True, timeout=400
    )
    assert done.returncode == 0, done.stderr[-4000:]
    assert len(re.findall(r"^block \d+ ran$", done.stdout, re.M)) == len(python)  # a block's own output may say "ran" too


def quick_lines() -> list[str]:
    lines = []
    for marker, body in blocks("bash"):
        if marker == "quick":
            joined = body.replace("\\\n", " ")
            lines += [line.split("  #")[0].strip() for line in joined.splitlines() if line.strip() and not line.startswith("#")]
    return lines


def test_every_quick_shell_line_runs(workdir):
    folder, environment = workdir
    lines = quick_lines()
    assert len(lines) >= 4 and any(line.startswith("dcbf render") for line in lines)
    for line in lines:
        args = shlex.split(line)
        if args[0] == "python":
            args[0] = sys.executable
        done = subprocess.run(args, cwd=folder, env=environment, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-3000:]}"


# -- the numbers the README quotes come from the results it names -------------------------


def table_rows(heading: str) -> list[list[str]]:
    """The cells of the first markdown table after the line that starts with `heading`."""
    text = README[README.index(heading) :]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):
                rows.append([cell.strip() for cell in line.strip("|").split("|")])
        elif rows:
            break
    return rows[1:]  # without the header


def percent(x: float) -> str:
    return f"{100 * x:.0f}%"


def committed(path: Path) -> dict[tuple[str, int], dict]:
    return {(r["method"], int(r["objects"])): r for r in csv.DictReader(path.open())}


def test_the_benchmark_table_is_docs_benchmark_results():
    results = committed(ROOT / "docs" / "benchmark" / "results.csv")
    method = {
        "Do Nothing": "do_nothing", "Back-stepping": "backstep", "APF": "apf", "Initial (margin 0.1)": "initial",
        "**Ours (σ = 0.01, margin 0.08)**": "ours:bottles4-hold10-refined-s0.01", "Ours (σ = 0.02, margin 0.08)": "ours:bottles4-hold10-refined-s0.02",
        "Oracle (20 tasks)": "oracle",
    }
    rows = table_rows("Measured (`docs/benchmark/results.md`")
    assert [r[0] for r in rows] == list(method)
    for row in rows:
        for cell, n in zip(row[1:5], (4, 10, 20, 40)):
            assert cell.strip("*") == percent(float(results[(method[row[0]], n)]["safe_and_reach"])), (row[0], n)


def test_the_control_period_table_is_docs_benchmark_periods():
    rows = table_rows("`docs/benchmark-periods/`):")
    assert len(rows) == 4
    for row in rows:
        ms = re.match(r"(\d+) ms", row[0]).group(1)
        results = committed(ROOT / "docs" / "benchmark-periods" / f"{ms}ms" / "results.csv")
        nothing = results[("do_nothing", 40)]
        ours = results[("ours:bottles4-hold10-refined-s0.01", 40)]
        wilson = lambda r, key: f"{percent(float(r[key]))} [{100 * float(r[key + '_lo']):.0f}–{100 * float(r[key + '_hi']):.0f}]"
        assert row[1:] == [wilson(nothing, "safe_and_reach"), wilson(ours, "safe_and_reach"), wilson(ours, "safe")], ms


def test_the_zoo_table_is_the_cards():
    from dcbf_zoo.zoo.load import default_cards_dir, read_record

    rows = table_rows("Published so far (`dcbf zoo list`")
    assert len(rows) == 10
    for row in rows:
        record = read_record(default_cards_dir() / row[0].strip("`"))
        assert row[1] == f"{record.dataset['name']}@{record.dataset['version']}"
        assert (row[3], row[4]) == (f"{record.metrics['acc_safe']:.3f}", f"{record.metrics['acc_unsafe']:.3f}")
        assert row[7].split()[0] == f"{record.filter_config.margin:g}"


def test_the_relabelling_counts_are_the_manifests():
    manifest = json.loads((ROOT / "datasets" / "bottles-4" / "manifest.json").read_text())
    r007 = next(p for p in manifest["parts"] if p["id"] == "r007")["producer"]
    assert f"({r007['to_unsafe']} of {r007['labelled']:,} on bottles-4, all safe → unsafe)" in README.replace("\n", " ")


def test_the_panda_table_is_docs_panda_results():
    method = {"Do Nothing": "do_nothing", "Ours (σ = 0.01)": "ours:bottles4-hold10-refined-s0.01", "Oracle": "oracle"}
    rows = table_rows("Measured on the benchmark's tasks (`docs/panda/")
    assert len(rows) == 6
    for row in rows:
        results = committed(ROOT / "docs" / "panda" / row[1] / "results.csv")
        for cell, n in zip(row[2:6], (4, 10, 20, 40)):
            assert cell.strip("*") == percent(float(results[(method[row[0]], n)]["safe_and_reach"])), (row[0], row[1], n)
