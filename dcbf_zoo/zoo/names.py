"""Zoo names and aliases: exact identifiers, checked wherever one is written (`publish`,
`rewrite_record`, every `BarrierRecord`) or looked up (`load_barrier`).

Exact means the whole string, ASCII only: `fullmatch`, so no trailing newline slips past a `$`;
explicit ASCII ranges, so no Cyrillic look-alike of `recommended`; no path separator, no leading
dot, never empty. A name is a folder of the zoo and an alias points at one, so both follow one rule.
"""

from __future__ import annotations

import re
from typing import Any

PATTERN = r"[a-z0-9][a-z0-9._-]{1,80}"
NAME = re.compile(PATTERN + r"\Z", re.ASCII)
"""A zoo name: what `publish` accepts and `load_barrier` looks up in the zoo's search path
(`dcbf_zoo.places`). Anchored at the end with `\\Z`, so `NAME.match` is exact too."""
NAME_RULE = f"2 to 81 ASCII lower-case letters, digits, '.', '-' or '_', starting with a letter or digit ({PATTERN})"


def is_name(value: Any) -> bool:
    """Whether `value` is, exactly, a zoo name."""
    return isinstance(value, str) and NAME.fullmatch(value) is not None


def alias_problem(name: Any, aliases: Any) -> str | None:
    """Why `aliases` cannot be the aliases of the barrier `name` (one line), or None: they must be
    a list of distinct zoo names, none of them the barrier's own name."""
    if not isinstance(aliases, list):
        return f"aliases {aliases!r} of {name!r}: a {type(aliases).__name__}; expected a list of zoo names"
    for k, alias in enumerate(aliases):
        if not is_name(alias):
            return f"alias {alias!r} of {name!r}: not a zoo name; expected {NAME_RULE}"
        if alias == name:
            return f"alias {alias!r} of {name!r}: the barrier's own name; expected a zoo name other than it"
        if alias in aliases[:k]:
            return f"alias {alias!r} of {name!r}: listed twice; expected each alias once"
    return None
