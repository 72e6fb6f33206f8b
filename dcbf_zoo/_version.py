"""The package's version, and the versions of the stack its results depend on, in a module of
their own so that any layer can record them.

Physics results (every rollout, label and benchmark row) depend on MuJoCo's version and float
order; a barrier's answers on torch's kernels; both on NumPy. Every shipped result records these
three as `stack_versions()` gives them, and whatever compares against a recorded result asks
`differences()` first, so that a newer simulator is named rather than read as a regression.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import metadata

__version__ = "0.1.0"

STACK = ("mujoco", "torch", "numpy")
"""The packages whose versions a shipped result records (their distribution names on PyPI)."""


def stack_versions() -> dict[str, str]:
    """{"mujoco": ..., "torch": ..., "numpy": ...} as installed here (read from the installed
    distributions' metadata, so nothing heavy is imported; "missing" for one that is not)."""
    found = {}
    for name in STACK:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "missing"
    return found


def public(version: str) -> str:
    """A version without its local label: torch's "2.13.0+cpu" and a CUDA "2.13.0" are one release."""
    return version.split("+", 1)[0]


def differences(recorded: Mapping[str, str] | None, now: Mapping[str, str] | None = None) -> list[str]:
    """How the stack here differs from one a result recorded, one "mujoco 4.0.1 there, 4.1.0 here"
    per package; [] when they agree or the result recorded nothing to compare."""
    now = stack_versions() if now is None else now
    return [
        f"{name} {recorded[name]} there, {now.get(name, 'missing')} here"
        for name in STACK
        if recorded and name in recorded and public(str(recorded[name])) != public(str(now.get(name, "missing")))
    ]


def describe(versions: Mapping[str, str]) -> str:
    """"MuJoCo 4.0.1, torch 2.13.0, NumPy 2.4.6" (the packages recorded, in STACK order)."""
    names = {"mujoco": "MuJoCo", "torch": "torch", "numpy": "NumPy"}
    return ", ".join(f"{names[k]} {versions[k]}" for k in STACK if k in versions)
