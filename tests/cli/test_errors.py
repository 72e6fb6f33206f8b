"""Every bad input to `dcbf` ends in one line on stderr that names it; never a traceback."""

from __future__ import annotations

import shutil

import pytest

from dcbf_zoo.cli import main, one_line

QUICK = ["--workers", "1", "--quiet"]

# (id, argv with {file} = an existing file, {dataset} = a tiny dataset, {broken} = one whose
# base part has broken JSON, {tmp} = an empty folder; exit code; what stderr must name)
CASES = [
    ("collect-out-is-a-file", ["collect", "--out", "{file}", "--objects", "4", "--episodes", "1", *QUICK], 2, ["{file}"]),
    ("benchmark-out-is-a-file", ["benchmark", "--out", "{file}", "--methods", "do_nothing", "--objects", "4", "--episodes", "1", *QUICK], 2, ["{file}"]),
    ("demo-out-below-a-file", ["demo", "--objects", "4", "--out", "{file}/demo.png", "--controllers", "do_nothing"], 2, ["{file}"]),
    ("demo-out-is-a-folder", ["demo", "--objects", "4", "--out", "{tmp}", "--controllers", "do_nothing"], 2, ["{tmp}"]),
    ("export-out-is-a-file", ["dataset", "export-hf", "--dataset", "{dataset}", "--out", "{file}"], 2, ["{file}"]),
    ("publish-missing-checkpoint", ["publish", "--checkpoint", "{tmp}/missing.ckpt", "--barrier", "tiny-barrier", "--cards-dir", "{tmp}"], 2, ["missing.ckpt"]),
    ("benchmark-ours-without-a-barrier", ["benchmark", "--methods", "ours", "--out", "{tmp}/bench"], 2, ["'ours'", "ours:<published barrier>"]),
    ("info-broken-part", ["dataset", "info", "--dataset", "{broken}"], 2, ["base.zarr"]),
    ("validate-broken-part", ["dataset", "validate", "--dataset", "{broken}"], 1, ["{broken}", "problem"]),
    ("export-broken-part", ["dataset", "export-hf", "--dataset", "{broken}", "--out", "{tmp}/hf"], 2, ["base.zarr"]),
    ("negative-objects", ["collect", "--out", "{tmp}/d", "--objects", "-3", "--episodes", "1"], 2, ["--objects", "-3", ">= 1"]),
    ("zero-workers", ["collect", "--out", "{tmp}/d", "--objects", "4", "--episodes", "1", "--workers", "0"], 2, ["--workers", "0", ">= 1"]),
    ("negative-workers", ["collect", "--out", "{tmp}/d", "--objects", "4", "--episodes", "1", "--workers", "-1"], 2, ["--workers", "-1"]),
    ("negative-episodes", ["collect", "--out", "{tmp}/d", "--objects", "4", "--episodes", "-1"], 2, ["--episodes", "-1"]),
    ("benchmark-negative-episodes", ["benchmark", "--episodes", "-1"], 2, ["--episodes", "-1"]),
    ("benchmark-zero-objects", ["benchmark", "--objects", "4", "0"], 2, ["--objects", "got 0"]),
    ("value-map-negative-objects", ["value-map", "--barrier", "bottles4-initial", "--objects", "-3"], 2, ["--objects", "-3"]),
    ("not-a-number", ["demo", "--objects", "many"], 2, ["'many'"]),
]


@pytest.fixture
def places(tmp_path, dataset) -> dict[str, str]:
    file = tmp_path / "a-file"
    file.write_text("not a folder")
    broken = tmp_path / "broken"
    shutil.copytree(dataset, broken)
    (broken / "parts" / "base.zarr" / "zarr.json").write_text('{"zarr_format": 3, "node_type": ')
    empty = tmp_path / "empty"
    empty.mkdir()
    return {"file": str(file), "dataset": str(dataset), "broken": str(broken), "tmp": str(empty)}


def _command(argv: list[str]) -> str:
    """The words that name the subcommand, as every error line starts with them."""
    words = argv[:2] if argv[0] in ("dataset", "plot") else argv[:1]
    return "dcbf " + " ".join(words)


@pytest.mark.parametrize("argv, code, named", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_line_naming_it(argv, code, named, places, capsys):
    argv = [a.format(**places) for a in argv]
    assert main(argv) == code
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(_command(argv) + ":"), lines[0]
    assert "Traceback" not in err
    for text in named:
        assert text.format(**places) in lines[0], (text, lines[0])


def test_debug_lets_the_error_through_with_its_traceback(tmp_path):
    with pytest.raises(ValueError, match="missing.ckpt"):
        main(["--debug", "publish", "--checkpoint", str(tmp_path / "missing.ckpt"), "--barrier", "tiny-barrier"])


def test_an_unexpected_error_is_still_one_line_and_says_what_it_is():
    assert one_line(IndexError("list index\nout of range")) == "IndexError: list index out of range (dcbf --debug ... shows where)"
    assert one_line(ValueError("episodes=0: expected at least 1")) == "episodes=0: expected at least 1"
