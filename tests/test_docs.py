"""The documentation runs as pasted: the README and every page of the site (mkdocs.yml's nav).

- `mkdocs build --strict` passes (a broken link, a missing page or a docstring mkdocstrings
  cannot render fails it).
- Every Python block runs, and every shell block marked quick, in a fresh folder outside the
  repository. The other shell blocks (collection, training, full benchmarks, clusters) are not
  run, but every `dcbf` line in them must parse with today's options, and every script a
  `python` line names must exist.
- The numbers the pages quote are those of the committed results they name (the benchmark, the
  control-period runs, the Panda runs, the dataset's manifest, the cards).

A block may be preceded by an HTML comment the test reads (MkDocs does not show it):
  `<!-- test: small "A" -> "B" -->`  run the Python block with each A replaced by B (smaller inputs);
  `<!-- test: quick -->`             run every line of the shell block (continuations joined);
  `<!-- test: not run, WHY -->`      a shell block not run here (a long job, a cluster, a write into
                                     the shipped zoo), and why. Every shell block says one or the other.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(?:<!--\s*test:(?P<marker>[^>]*?)\s*-->\s*\n)?```(?P<lang>[a-z]*)\n(?P<body>.*?)^```", re.S | re.M)
SUBSTITUTION = re.compile(r'"([^"]+)"\s*->\s*"([^"]*)"')
LANGUAGES = {"python", "bash", "text", "yaml"}
"""What a fenced block may be: the first two are run or checked, the others are output and files."""
LINKED = ("datasets", "cards", "docs", "recipes", "benchmarks")
"""Repository folders the snippets name by relative path, linked into the folder they run in."""


def nav_pages(nav=None) -> list[str]:
    """Every page of mkdocs.yml's nav, relative to docs/, in order."""
    if nav is None:
        nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]
    pages = []
    for entry in nav:
        for value in entry.values() if isinstance(entry, dict) else [entry]:
            pages += nav_pages(value) if isinstance(value, list) else [value]
    return pages


PAGES = ["README.md"] + [f"docs/{page}" for page in nav_pages()]
"""The README and the site's pages, relative to the repository, in reading order."""


def page(name: str) -> str:
    return (ROOT / name).read_text()


@dataclass(frozen=True)
class Block:
    page: str
    lang: str
    marker: str
    body: str


def all_blocks() -> list[Block]:
    return [
        Block(name, m["lang"], (m["marker"] or "").strip(), m["body"]) for name in PAGES for m in BLOCK.finditer(page(name))
    ]


def blocks(lang: str) -> list[Block]:
    return [b for b in all_blocks() if b.lang == lang]


def prepared(block: Block) -> str:
    body = block.body
    if block.marker.startswith("small"):
        pairs = SUBSTITUTION.findall(block.marker)
        assert pairs, f"{block.page}: a 'small' marker names no substitution: {block.marker!r}"
        for old, new in pairs:
            assert old in body, f"{block.page}: {old!r} is not in the block it is to shrink"
            body = body.replace(old, new)
    return body


def test_every_block_has_a_known_language():
    unknown = [(b.page, b.lang, b.body[:60]) for b in all_blocks() if b.lang not in LANGUAGES]
    assert not unknown, f"fenced blocks must say one of {sorted(LANGUAGES)}: {unknown}"


def test_every_shell_block_says_whether_it_runs():
    undecided = [(b.page, b.body[:60]) for b in blocks("bash") if not (b.marker == "quick" or b.marker.startswith("not run, "))]
    assert not undecided, f"mark each shell block `<!-- test: quick -->` or `<!-- test: not run, WHY -->`: {undecided}"


def test_the_site_builds_strict(tmp_path):
    site = tmp_path / "site"
    environment = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT, env=environment, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for name in nav_pages():
        built = site / ("index.html" if name == "index.md" else name.removesuffix(".md") + "/index.html")
        assert built.is_file(), f"{name} was not built"
    api = (site / "api" / "index.html").read_text()
    assert 'id="dcbf_zoo.runtime.SafetyFilter.step"' in api  # the reference is read from the docstrings


# -- running the blocks -------------------------------------------------------------------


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
for number, (where, code) in enumerate(blocks, 1):
    try:
        exec(compile(code, where, "exec"), {{"__name__": "__main__"}})
    except BaseException:
        print(f"{{where}} failed:\\n{{code}}", file=sys.stderr)
        traceback.print_exc()
        sys.exit(1)
    print(f"block {{number}} ran", flush=True)
"""


def test_every_python_block_runs(workdir):
    folder, environment = workdir
    python = blocks("python")
    assert len(python) >= 10 and {b.page for b in python} >= {"README.md", "docs/filter.md", "docs/zoo.md"}
    numbered = [(f"{b.page}, python block {i}", prepared(b)) for i, b in enumerate(python, 1)]
    # one interpreter for them all (imports once), each block in a namespace of its own
    done = subprocess.run(
        [sys.executable, "-c", RUNNER.format(blocks=numbered)], cwd=folder, env=environment, capture_output=True, text=True, timeout=500
    )
    assert done.returncode == 0, done.stderr[-4000:]
    assert len(re.findall(r"^block \d+ ran$", done.stdout, re.M)) == len(python)  # a block's own output may say "ran" too


def shell_lines(quick: bool) -> list[tuple[str, str]]:
    """(page, command) of every line of the shell blocks that are (or are not) marked quick."""
    lines = []
    for block in blocks("bash"):
        if (block.marker == "quick") == quick:
            joined = block.body.replace("\\\n", " ")
            for line in joined.splitlines():
                if line.strip() and not line.startswith("#"):
                    lines += [(block.page, command.strip()) for command in line.split("  #")[0].split(" && ")]
    return lines


def test_every_quick_shell_line_runs(workdir):
    folder, environment = workdir
    lines = [line for _, line in shell_lines(quick=True)]
    assert len(lines) >= 4 and any(line.startswith("dcbf render") for line in lines)
    for line in lines:
        args = shlex.split(line)
        if args[0] == "python":
            args[0] = sys.executable
        done = subprocess.run(args, cwd=folder, env=environment, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{line}\n{done.stderr[-3000:]}"


PLACEHOLDER = re.compile(r"\.\.\.|\bNAME\b|\bHEAD\b|[<>|]")
"""A line that stands for many (`dcbf collect ... --resume`, `--barrier NAME`) is not a command."""


def test_every_command_not_run_still_parses():
    """The shell lines not run here are today's commands: each `dcbf` line parses with the CLI's
    own parser (nothing runs), each script a `python` line names is in the repository."""
    import contextlib
    import io

    from dcbf_zoo.cli import build_parser

    parser = build_parser()  # once: building it takes most of a second, parsing a line does not

    def parse(argv: list[str]):
        try:
            return parser.parse_args(argv)
        except SystemExit as stop:  # a bad option, reported in one line on stderr
            return stop.code if isinstance(stop.code, int) else 2

    checked, wrong = 0, []
    for where, line in shell_lines(quick=False):
        words = shlex.split(line)
        while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # MASTER_ADDR=... python ...
            words = words[1:]
        if not words or PLACEHOLDER.search(line):
            continue
        if words[0] == "dcbf":
            with contextlib.redirect_stderr(io.StringIO()) as said:
                if isinstance(parse(words[1:]), int):
                    wrong.append(f"{where}: `{line}`: {said.getvalue().strip()}")
            checked += 1
        elif words[0] == "python" and words[1].endswith(".py"):
            if not (ROOT / words[1]).is_file():
                wrong.append(f"{where}: `{line}` names a script that is not there")
            checked += 1
    assert not wrong, "\n".join(wrong)
    assert checked >= 30


# -- the numbers the pages quote come from the results they name ---------------------------


def table_rows(text: str, heading: str) -> list[list[str]]:
    """The cells of the first markdown table after the line that starts with `heading`."""
    text = text[text.index(heading) :]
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
    results = committed(ROOT / "docs" / "rates" / "paper" / "results.csv")
    method = {
        "Do Nothing": "do_nothing", "Back-stepping": "backstep", "APF": "apf", "Initial (margin 0.1)": "initial",
        "**Ours (σ = 0.01, margin 0.08)**": "ours:bottles4-hold10-refined-s0.01", "Ours (σ = 0.02, margin 0.08)": "ours:bottles4-hold10-refined-s0.02",
        "Oracle (20 tasks)": "oracle",
    }
    rows = table_rows(page("docs/results/benchmark.md"), "Measured ([`docs/rates/paper/results.md`]")
    assert [r[0] for r in rows] == list(method)
    for row in rows:
        for cell, n in zip(row[1:5], (4, 10, 20, 40)):
            assert cell.strip("*") == percent(float(results[(method[row[0]], n)]["safe_and_reach"])), (row[0], n)


def test_the_control_period_table_is_docs_benchmark_periods():
    rows = table_rows(page("docs/results/benchmark.md"), "Measured on the same 50 seeded 40-bottle tasks per period")
    assert len(rows) == 4
    for row in rows:
        ms = re.match(r"(\d+) ms", row[0]).group(1)
        results = committed(ROOT / "docs" / "rates" / "periods" / f"{ms}ms" / "results.csv")
        nothing = results[("do_nothing", 40)]
        ours = results[("ours:bottles4-hold10-refined-s0.01", 40)]
        wilson = lambda r, key: f"{percent(float(r[key]))} [{100 * float(r[key + '_lo']):.0f}–{100 * float(r[key + '_hi']):.0f}]"
        assert row[1:] == [wilson(nothing, "safe_and_reach"), wilson(ours, "safe_and_reach"), wilson(ours, "safe")], ms


def check_zoo_table(text: str, heading: str) -> None:
    """The zoo's table under `heading` is the cards: one row per shipped barrier, its data,
    validation accuracies and filter margin as its card records them."""
    from dcbf_zoo.zoo.load import default_cards_dir, read_record

    rows = table_rows(text, heading)
    shipped = sorted(p.name for p in default_cards_dir().iterdir() if (p / "README.md").is_file())
    assert sorted(row[0].strip("`*") for row in rows) == shipped
    for row in rows:
        record = read_record(default_cards_dir() / row[0].strip("`*"))
        assert row[1] == f"{record.dataset['name']}@{record.dataset['version']}"
        assert (row[3], row[4]) == (f"{record.metrics['acc_safe']:.3f}", f"{record.metrics['acc_unsafe']:.3f}")
        assert row[7].split()[0] == f"{record.filter_config.margin:g}"


def test_the_zoo_page_table_is_the_cards():
    check_zoo_table(page("docs/zoo.md"), "Published so far")


def test_the_relabelling_counts_are_the_manifests():
    manifest = json.loads((ROOT / "datasets" / "bottles-4" / "manifest.json").read_text())
    r007 = next(p for p in manifest["parts"] if p["id"] == "r007")["producer"]
    assert f"({r007['to_unsafe']} of {r007['labelled']:,} on bottles-4, all safe → unsafe)" in page("docs/datasets.md").replace("\n", " ")


def test_the_panda_table_is_docs_panda_results():
    method = {"Do Nothing": "do_nothing", "Ours (σ = 0.01)": "ours:bottles4-hold10-refined-s0.01", "Oracle": "oracle"}
    rows = table_rows(page("docs/panda.md"), "Measured on the benchmark's tasks ([`docs/rates/panda/`]")
    assert len(rows) == 6
    for row in rows:
        results = committed(ROOT / "docs" / "rates" / "panda" / row[1] / "results.csv")
        for cell, n in zip(row[2:6], (4, 10, 20, 40)):
            assert cell.strip("*") == percent(float(results[(method[row[0]], n)]["safe_and_reach"])), (row[0], row[1], n)
