"""`dcbf zoo`: the barriers that load in a table, and a line on stderr for each that does not."""

import shutil

from dcbf_zoo.cli import main
from dcbf_zoo.zoo.load import default_cards_dir


def test_an_entry_that_does_not_load_is_named_after_the_table(tmp_path, capsys):
    shutil.copytree(default_cards_dir() / "bottles4-initial", tmp_path / "bottles4-initial")
    assert main(["zoo", "--cards-dir", str(tmp_path)]) == 0
    assert "| bottles4-initial | bottles-4@base |" in capsys.readouterr().out
    shutil.copytree(tmp_path / "bottles4-initial", tmp_path / "bottles4-copy")  # its card names another barrier
    assert main(["zoo", "--cards-dir", str(tmp_path)]) == 1
    printed = capsys.readouterr()
    assert "| bottles4-initial |" in printed.out and "bottles4-copy" not in printed.out
    (line,) = printed.err.splitlines()
    assert line.startswith("dcbf zoo: bottles4-copy not listed: ") and "expected 'bottles4-copy'" in line
