"""Short functions (STYLE "For dcbf_zoo" 7): no function or method in `dcbf_zoo/` is longer than
`LIMIT` lines, read from the source with `ast` (from its `def` line to its last, docstring and
comments included; decorators not counted). A long procedure is a sequence of named steps."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "dcbf_zoo"
LIMIT = 60

ALLOWED: dict[str, int] = {}
"""Known exceptions while their folders are reworked, "path/in/dcbf_zoo.py::Qualified.name": lines.
Only `cli/` and `evaluation/` may appear here (issue 36), and only until they are split: an entry
that is gone or grew fails too, so the list only shrinks."""
ALLOWED_FOLDERS = ("cli/", "evaluation/")


def long_functions(root: Path, limit: int = LIMIT) -> dict[str, int]:
    """{"path::Qualified.name": lines} of every function under `root` longer than `limit` lines."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        where = path.relative_to(root).as_posix()

        def visit(node: ast.AST, prefix: str) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = child.end_lineno - child.lineno + 1
                    if lines > limit:
                        found[f"{where}::{prefix}{child.name}"] = lines
                    visit(child, f"{prefix}{child.name}.")
                elif isinstance(child, ast.ClassDef):
                    visit(child, f"{prefix}{child.name}.")
                else:
                    visit(child, prefix)

        visit(ast.parse(path.read_text(), str(path)), "")
    return found


def test_no_function_in_the_package_is_longer_than_the_limit():
    found = long_functions(PACKAGE)
    over = {name: n for name, n in found.items() if name not in ALLOWED or n > ALLOWED[name]}
    assert over == {}, f"functions over {LIMIT} lines (split them into named steps): " + ", ".join(f"{k} ({n})" for k, n in over.items())
    gone = sorted(set(ALLOWED) - set(found))
    assert gone == [], f"allowed long functions no longer over {LIMIT} lines: take them off ALLOWED: {gone}"


def test_only_the_folders_being_reworked_have_exceptions():
    assert [name for name in ALLOWED if not name.startswith(ALLOWED_FOLDERS)] == []


def test_the_rule_finds_a_long_function_and_a_long_method_by_name(tmp_path):
    body = lambda indent, n: "".join(f"{indent}x{k} = {k}\n" for k in range(n))  # noqa: E731
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mod.py").write_text(
        "def short():\n    return 1\n\n\ndef long():\n" + body("    ", LIMIT) + "\n\nclass A:\n    def m(self):\n" + body("        ", LIMIT)
    )
    (tmp_path / "sub" / "edge.py").write_text("def edge():\n" + body("    ", LIMIT - 1))  # exactly LIMIT lines: allowed
    assert long_functions(tmp_path) == {"sub/mod.py::long": LIMIT + 1, "sub/mod.py::A.m": LIMIT + 1}
