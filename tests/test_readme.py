"""The README is the front door: short, its example the shortest real use, its figures the
committed results', its links pages that exist. Its code blocks run with every page's
(`tests/test_docs.py`)."""

from __future__ import annotations

import csv
import re

from test_docs import BLOCK, PAGES, ROOT, check_zoo_table, nav_pages, page

README = page("README.md")


def test_the_readme_is_a_front_door():
    assert len(README.splitlines()) <= 250
    assert "![" in README and "docs/demo-40-bottles.gif" in README
    for command in ("make demo", "make test"):
        assert command in README


def test_the_example_filters_a_move_in_a_users_own_model_with_recommended():
    python = [m["body"] for m in BLOCK.finditer(README) if m["lang"] == "python"]
    assert len(python) == 1, "the README's one example; the others live on the pages"
    (example,) = python
    assert 'load_barrier("recommended")' in example and "MujocoSafetyFilter(" in example
    assert "from_xml_string" in example  # the user's own model, written inline
    assert len(example.strip().splitlines()) <= 16


def test_every_link_is_a_file_or_page_that_exists():
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README)
    assert len(links) >= 15
    for link in links:
        assert (ROOT / link).exists(), link
    linked_pages = {link for link in links if link.endswith(".md")}
    assert {f"docs/{name}" for name in nav_pages()} <= linked_pages | {"docs/index.md"}, "every page is linked"
    assert "README.md" == PAGES[0]


def test_the_zoo_table_is_the_cards():
    check_zoo_table(README, "Published so far (`dcbf zoo`")


def test_the_headline_rates_are_docs_benchmark_results():
    rates = {(r["method"], int(r["objects"])): r for r in csv.DictReader((ROOT / "docs" / "rates" / "paper" / "results.csv").open())}
    text = " ".join(README.split())
    for method, words in (
        ("ours:bottles4-hold10-refined-s0.01", "to the goal in {} of tasks"),
        ("do_nothing", "where going straight manages {}"),
        ("apf", "and APF {}"),
    ):
        cells = " / ".join(f"{100 * float(rates[(method, n)]['safe_and_reach']):.0f}" for n in (4, 10, 20, 40)) + "%"
        assert words.format(cells) in text, (method, cells)
    canonical = {(r["method"], int(r["objects"])): r for r in csv.DictReader((ROOT / "docs" / "rates" / "canonical" / "results.csv").open())}
    cells = " / ".join(f"{100 * float(canonical[('ours:mixed-canonical-refined', n)]['safe_and_reach']):.0f}" for n in (4, 10, 20, 40))
    assert f"The recommended barrier: {cells}%" in text


def test_the_example_does_what_its_comments_say(tmp_path, monkeypatch):
    """The nominal move runs into can0: the filter replaces it by a move of at most 1 cm that
    still makes progress, as the printed line says."""
    import numpy as np

    monkeypatch.chdir(tmp_path)
    (example,) = [m["body"] for m in BLOCK.finditer(README) if m["lang"] == "python"]
    namespace = {"__name__": "__main__"}
    exec(compile(example, "README example", "exec"), namespace)
    u_safe, info = namespace["u_safe"], namespace["info"]
    assert not info["nominal_kept"] and not info["untrusted"]
    assert np.linalg.norm(u_safe) <= 0.01 + 1e-9 and u_safe[0] > 0
    assert f"[{u_safe[0]:.4f} {u_safe[1]:.4f}] False" in example
