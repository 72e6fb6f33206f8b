"""Paths and commands that published records cite under names the repository has since changed.

A record lives inside its weights (`record.METADATA_KEY`), and the weights' checksum is in the
card, in the datasets' lineage and in exported graphs: a rename in the repository never rewrites
published weights. The card is rendered through `current` instead, so a card always cites what is
there today, while the record keeps the words it was published with (`record.metadata()` is
unchanged, and a record published today, which already cites the new names, renders the same).
"""

from __future__ import annotations

import re

RENAMED: tuple[tuple[str, str], ...] = (
    # the result folders: one per kind of result (docs/rates/<variant>/ for closed-loop rates)
    (r"docs/benchmark-(canonical|generalisation|headings|mixed|onestep|periods)\b", r"docs/rates/\1"),
    (r"docs/benchmark(?![\w-])", "docs/rates/paper"),
    (r"docs/panda/", "docs/rates/panda/"),
    (r"docs/import-example\b", "docs/examples/import-example"),
    # scripts folded into the benchmark entry points' subcommands
    (r"benchmarks/label_sensitivity\.py", "`python benchmarks/physics.py labels`"),
    (r"benchmarks/heading_physics\.py", "`python benchmarks/physics.py headings`"),
    # the CLI's one vocabulary: --checkpoint and --barrier NAME
    (r"dcbf publish (<[^>]*>) --name ", r"dcbf publish --checkpoint \1 --barrier "),
)
"""(old, new) as regular expressions, applied in order."""


def current(text: str) -> str:
    """`text` with every old name in `RENAMED` replaced by today's."""
    for old, new in RENAMED:
        text = re.sub(old, new, text)
    return text
