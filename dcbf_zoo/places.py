"""Where the package finds what it ships and what a user adds: published barriers and datasets.

A name (`bottles4-hold10-refined-s0.01`, `bottles-4`) is looked up in a search path, the first
folder that holds it wins:

1. the folder named by an environment variable (`$DCBF_ZOO_CARDS`, `$DCBF_ZOO_DATASETS`), if set;
2. the user's own folder, `$XDG_DATA_HOME/dcbf_zoo/<kind>` (default `~/.local/share/dcbf_zoo/<kind>`),
   where `dcbf publish` writes by default;
3. what ships with the package: `dcbf_zoo/_shipped/<kind>` inside an installed wheel (copied there
   from the repository by `setup.py` when the wheel is built), or the repository's own `cards/` and
   `datasets/` in a source checkout (an editable install).

An explicit folder given by the caller replaces the search path. A reference is a name unless it
is plainly a path (`is_path`): so a folder in the working directory never shadows a name.
"""

from __future__ import annotations

import os
from pathlib import Path

CARDS = "cards"
DATASETS = "datasets"
ENVIRONMENT = {CARDS: "DCBF_ZOO_CARDS", DATASETS: "DCBF_ZOO_DATASETS"}
"""The variable that puts a folder of each kind first in its search path."""

PACKAGE = Path(__file__).resolve().parent
SHIPPED = PACKAGE / "_shipped"
"""Inside a built wheel: the repository's cards/ and datasets/ as package data."""


def is_path(reference: str | Path) -> bool:
    """Whether a reference names a folder rather than an entry looked up by name: a `Path`, or a
    string holding a path separator, starting with "." or "~", or absolute."""
    if isinstance(reference, Path):
        return True
    separators = [os.sep, "/"] + ([os.altsep] if os.altsep else [])
    return any(s in reference for s in separators) or reference.startswith((".", "~")) or Path(reference).is_absolute()


def user_dir(kind: str) -> Path:
    """The user's own folder of `kind` ("cards" or "datasets"); it need not exist yet."""
    data_home = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(data_home) / "dcbf_zoo" / kind


def checkout_root() -> Path | None:
    """The source checkout the package is imported from, or None for an installed wheel."""
    root = PACKAGE.parent
    return root if (root / "pyproject.toml").is_file() and (root / "dcbf_zoo" / "__init__.py").is_file() else None


def shipped_dir(kind: str) -> Path:
    """What ships with the package: the wheel's package data, else the checkout's folder."""
    if (SHIPPED / kind).is_dir():
        return SHIPPED / kind
    root = checkout_root()
    return (root / kind) if root is not None else SHIPPED / kind


def search_path(kind: str, explicit: str | Path | None = None) -> list[Path]:
    """The folders a name of `kind` is looked up in, first wins (see the module docstring)."""
    if explicit:
        return [Path(explicit).expanduser()]
    folders = []
    env = os.environ.get(ENVIRONMENT[kind])
    if env:
        folders.append(Path(env).expanduser())
    folders += [user_dir(kind), shipped_dir(kind)]
    unique = []
    for folder in folders:  # a user folder may be the shipped one (a checkout's cards/ set by hand)
        if folder.resolve() not in [u.resolve() for u in unique]:
            unique.append(folder)
    return unique


def find(kind: str, name: str, explicit: str | Path | None = None, marker: str | None = None) -> Path | None:
    """The first folder `<dir>/<name>` of the search path (holding `marker`, if given), or None."""
    for folder in search_path(kind, explicit):
        candidate = folder / name
        if candidate.is_dir() and (marker is None or (candidate / marker).exists()):
            return candidate
    return None


def entries(kind: str, explicit: str | Path | None = None, marker: str | None = None) -> dict[str, Path]:
    """Every entry of the search path by name, each from the first folder that holds it."""
    found: dict[str, Path] = {}
    for folder in search_path(kind, explicit):
        if not folder.is_dir():
            continue
        for entry in sorted(folder.iterdir()):
            if entry.is_dir() and entry.name not in found and (marker is None or (entry / marker).exists()):
                found[entry.name] = entry
    return dict(sorted(found.items()))


def describe_search(kind: str, explicit: str | Path | None = None) -> str:
    """The search path as one phrase, for errors that say where a name was looked for."""
    return ", ".join(str(p) for p in search_path(kind, explicit))
