"""Everything the README, the docs, the cards and the dataset cards cite is there today.

A renamed folder, a script folded into an entry point or an option spelt anew leaves old citations
behind in prose that no code reads: these tests read it. Each text is scanned for

- repository paths (`docs/...`, `benchmarks/...`, `tools/...`, `examples/...`, `recipes/...`,
  `cards/...`, `datasets/...`, `tests/...`, `dcbf_zoo/...`) and relative markdown links, which must
  exist; a path a command writes (`--out`, `--still`, ...) is exempt unless it is under `docs/`,
  where what commands wrote is committed;
- `dcbf ...` commands, in code spans and blocks: each subcommand must be one the CLI has and each
  option one it takes (checked against the CLI's own argparse parser, nothing runs); a whole
  command in a shell block, without placeholders, must also parse as given;
- `python benchmarks/ENTRY.py COMMAND ...` commands: the entry point's subcommand and options, the
  same way, against its `Suite`'s parser.

A citation that stands for many (`datasets/<name>`, `dcbf collect ... --resume`) is checked as far
as it is spelt out.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import re
import shlex
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP = ("docs", "benchmarks", "tools", "examples", "recipes", "cards", "datasets", "tests", "dcbf_zoo")
"""Folders of the repository whose paths the texts cite."""
PATH = re.compile(rf"(?<![\w./-])(?:{'|'.join(TOP)})/[\w.\-/]*")
BUILT = ("dcbf_zoo/_shipped",)
"""Paths a build makes (setup.py copies the zoo and the dataset there in a wheel), not in a checkout."""
LINK = re.compile(r"\]\(([^)\s]+)\)")
OUTPUT = re.compile(r"--(?:out|gif|still|video|cell|png)[ =](\S+)")
"""Options after which a command names what it writes."""
CODE = re.compile(r"```(?P<lang>[a-z]*)\n(?P<block>.*?)^```|`(?P<span>[^`\n]+)`", re.S | re.M)
COMMAND = re.compile(r"(?<![\w./-])(?:dcbf|python) (?=\S)")
PLACEHOLDER = re.compile(r"<[^>]*>")
ANY = "<any>"
"""A placeholder's word (`<best ckpt>`, `<command>`): a value, or a subcommand not checked."""
MANY = "..."


def citing_texts() -> list[Path]:
    """The README, every page and result page of the docs, the zoo's cards, the datasets' cards."""
    found = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), *sorted((ROOT / "cards").rglob("*.md"))]
    return found + sorted((ROOT / "datasets").glob("README.md")) + sorted((ROOT / "datasets").glob("*/README.md"))


TEXTS = citing_texts()


def name(path: Path) -> str:
    return str(path.relative_to(ROOT))


# -- paths ---------------------------------------------------------------------------------


def written_by_commands(texts: list[Path]) -> set[str]:
    """What the texts' commands write (their --out and kin), outside docs/: a dataset a card's
    command collects (`--out datasets/mixed-6`) may be cited in any text as what it read."""
    found = (m.strip("`'\",;)") for path in texts for m in OUTPUT.findall(path.read_text()))
    return {m for m in found if not m.startswith("docs/")}


OUTPUTS = written_by_commands(TEXTS)


def missing_path(cited: str, after: str, outputs: set[str]) -> bool:
    """Whether a cited repository path is not there. `after` is the text that follows it: a
    placeholder (`datasets/<name>`, `docs/rates/*`) leaves the part before it to check."""
    if after[:1] == "*":
        return not list(ROOT.glob(cited + "*"))
    if after[:1] in "<{[":
        cited = cited.rsplit("/", 1)[0]
    cited = cited.rstrip(".,:;")
    if cited.startswith(BUILT):
        return False
    if any(cited == out or cited.startswith(out.rstrip("/") + "/") for out in outputs):
        return False
    return not (ROOT / cited).exists()


def stale_paths(path: Path) -> list[str]:
    """`file: path` for each repository path the file cites that is not there."""
    text = path.read_text()
    return [
        f"{name(path)}: {m.group(0)}"
        for m in PATH.finditer(text)
        if text[m.start() - 2 : m.start()] != "]("  # a link: relative to the file (`stale_links`)
        and missing_path(m.group(0), text[m.end() : m.end() + 1], OUTPUTS)
    ]


def stale_links(path: Path) -> list[str]:
    """`file: target` for each relative markdown link or picture of the file whose target is not there."""
    wrong = []
    for target in LINK.findall(path.read_text()):
        target = target.split("#", 1)[0]
        if target and not re.match(r"[a-z]+:", target) and not (path.parent / target).exists():
            wrong.append(f"{name(path)}: link {target}")
    return wrong


# -- commands ------------------------------------------------------------------------------


def commands_in(text: str) -> list[tuple[str, bool]]:
    """(command, whole) for each `dcbf` or `python` command in the text's code: `whole` when it is
    a line of a shell block (a command as typed, not a mention of one in prose)."""
    found = []
    for m in CODE.finditer(text):
        code, whole = (m["block"], m["lang"] == "bash") if m["block"] is not None else (m["span"], False)
        for line in code.replace("\\\n", " ").splitlines():
            line = line.lstrip("$ ")
            for piece in re.split(r"\s(?:&&|\|\||\||;|#)\s|\s#|^#", line):
                start = COMMAND.search(piece)
                if start:
                    found.append((piece[start.start() :].strip(), whole and start.start() == 0))
    return found


def words_of(command: str) -> list[str]:
    """The command's words; a placeholder (`<best ckpt>`) stands as one word."""
    command = PLACEHOLDER.sub(ANY, command)
    try:
        return shlex.split(command)
    except ValueError:  # an unclosed quote in prose
        return command.split()


def takes(action: argparse.Action) -> tuple[int, float]:
    """The least and most words an argparse action takes."""
    nargs = action.nargs
    if nargs is None:
        return 1, 1
    if isinstance(nargs, int):
        return nargs, nargs
    return {"?": (0, 1), "*": (0, float("inf")), "+": (1, float("inf"))}.get(nargs, (0, float("inf")))


def subcommand(parser: argparse.ArgumentParser, words: list[str], said: list[str]) -> tuple[argparse.ArgumentParser, list[str]] | str:
    """Descend `words` through the parser's subcommands: the innermost parser and the words left,
    or what is wrong."""
    while True:
        groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        while words and groups and words[0] in parser._option_string_actions:
            words = words[1:]  # dcbf --debug benchmark ...
        if not groups or not words or words[0] == MANY:
            return parser, words
        if words[0] == ANY:  # `dcbf --debug <command> ...`: any subcommand
            return parser, []
        if words[0] not in groups[0].choices:
            return f"`{' '.join(said)}` has no subcommand {words[0]!r} (it has {', '.join(groups[0].choices)})"
        parser, said, words = groups[0].choices[words[0]], [*said, words[0]], words[1:]


def refused(parser: argparse.ArgumentParser, words: list[str], prog: str) -> str | None:
    """What of `words` the parser would refuse, checked option by option: an unknown subcommand
    or option, or more bare words than it has positional arguments. Values and required options
    are not checked (a mention in prose may leave them out)."""
    found = subcommand(parser, words, [prog])
    if isinstance(found, str):
        return found
    parser, words = found
    positional = [a for a in parser._actions if not a.option_strings and not isinstance(a, argparse._SubParsersAction)]
    room, bare, k = sum(takes(a)[1] for a in positional), [], 0
    while k < len(words):
        word, k = words[k], k + 1
        if word == MANY:
            return None  # stands for many: what follows may be anything
        if not word.startswith("--"):
            bare.append(word)
            continue
        action = parser._option_string_actions.get(word.split("=", 1)[0])
        if action is None:
            return f"{word.split('=', 1)[0]} is not an option of `{parser.prog}`"
        if "=" not in word:
            most = takes(action)[1]
            while most and k < len(words) and not words[k].startswith("--") and words[k] != MANY:
                k, most = k + 1, most - 1
    if len(bare) > room:
        return f"`{parser.prog}` takes {room} positional arguments; given {bare}"
    return None


@cache
def dcbf_parser() -> argparse.ArgumentParser:
    from dcbf_zoo.cli import build_parser

    return build_parser()


@cache
def entry_point_parser(script: str) -> argparse.ArgumentParser | None:
    """The parser of a benchmark entry point (a `Suite` named `suite`), or None for another script."""
    spec = importlib.util.spec_from_file_location(f"cited_{Path(script).stem}", ROOT / script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    suite = getattr(module, "suite", None)
    return suite.parser() if suite is not None else None


def parses_whole(words: list[str]) -> str | None:
    """The CLI's own complaint about a whole `dcbf` command, or None when it parses (its parser
    built once: `dcbf_zoo.cli.parse` builds one a call)."""
    with contextlib.redirect_stderr(io.StringIO()) as said:
        try:
            dcbf_parser().parse_args(words)
        except SystemExit:
            return said.getvalue().strip() or "does not parse"
    return None


def command_problem(command: str, whole: bool) -> str | None:
    """What is wrong with one cited command, or None."""
    words = words_of(command)
    while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # MASTER_ADDR=... python ...
        words = words[1:]
    if words[:1] == ["dcbf"]:
        problem = refused(dcbf_parser(), words[1:], "dcbf")
        if problem is None and whole and MANY not in command and not PLACEHOLDER.search(command):
            problem = parses_whole(words[1:])
        return problem
    script = words[1] if len(words) > 1 and words[0] == "python" else ""
    if not script.endswith(".py"):
        return None
    if not (ROOT / script).is_file():
        return f"{script} is not there"
    if script.startswith("benchmarks/") and (parser := entry_point_parser(script)) is not None:
        return refused(parser, words[2:], script)
    return None


def stale_commands(path: Path) -> list[str]:
    """`file: command: what is wrong` for each command the file cites that would not run today."""
    found = commands_in(path.read_text())
    return [f"{name(path)}: `{c}`: {p}" for c, whole in found if (p := command_problem(c, whole))]


# -- the tests -----------------------------------------------------------------------------


def test_the_scan_covers_the_front_door_the_docs_and_the_cards():
    names = {name(p) for p in TEXTS}
    assert {"README.md", "docs/develop.md", "cards/README.md", "datasets/README.md", "datasets/bottles-4/README.md"} <= names
    assert {"docs/rates/paper/results.md", "docs/latency/README.md", "cards/mixed-canonical-refined/README.md"} <= names


@pytest.mark.parametrize("path", TEXTS, ids=name)
def test_every_cited_path_is_there(path):
    wrong = stale_paths(path) + stale_links(path)
    assert not wrong, "cited but not in the repository:\n" + "\n".join(wrong)


@pytest.mark.parametrize("path", TEXTS, ids=name)
def test_every_cited_command_parses_today(path):
    wrong = stale_commands(path)
    assert not wrong, "commands that would not run today:\n" + "\n".join(wrong)


def test_the_checks_catch_what_they_are_for():
    """Each rule refuses a planted stale citation (and passes today's spelling of it)."""
    assert missing_path("docs/benchmark-onestep", ")", set()) and not missing_path("docs/rates/onestep", ")", set())
    assert not missing_path("datasets/mixed-6", " ", {"datasets/mixed-6"}) and missing_path("docs/nowhere", " ", set())
    assert not missing_path("datasets/", "<", set()) and missing_path("docs/benchmark", "*", set())
    assert command_problem("dcbf dataset validate PATH", whole=False)
    assert command_problem("dcbf dataset validate --dataset PATH", whole=False) is None
    assert "--name" in command_problem("dcbf publish <best ckpt> --name b --margin 0.02", whole=False)
    assert command_problem("dcbf publish --checkpoint <best ckpt> --barrier b --margin 0.02", whole=False) is None
    assert "no subcommand" in command_problem("dcbf benchmarks --out x", whole=False)
    assert command_problem("dcbf benchmark --episodes many", whole=True) and command_problem("dcbf benchmark --episodes many", whole=False) is None
    assert command_problem("dcbf collect ... --resume", whole=True) is None
    assert "is not there" in command_problem("python benchmarks/label_sensitivity.py", whole=False)
    assert "no subcommand" in command_problem("python benchmarks/physics.py label-sensitivity", whole=False)
    assert command_problem("python benchmarks/physics.py labels --states 2", whole=False) is None
    assert commands_in("a `dcbf zoo` and\n```bash\ndcbf zoo  # then: dcbf publish X\n```\n") == [
        ("dcbf zoo", False), ("dcbf zoo", True), ("dcbf publish X", False)
    ]
