"""The pinned stack (what `make setup` installs: constraints.txt and the Makefile's TORCH_SPEC), and
the skip of tests whose closed-loop results are exact only on it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dcbf_zoo._version import describe, differences, stack_versions

ROOT = Path(__file__).resolve().parents[1]


def pinned_versions() -> dict[str, str]:
    """{"mujoco", "torch", "numpy"} as set-up pins them."""
    lines = (ROOT / "constraints.txt").read_text().splitlines()
    found = {m[1]: m[2] for line in lines if (m := re.fullmatch(r"(mujoco|numpy)==(\S+)", line.strip()))}
    torch = re.search(r"^TORCH_SPEC \?= torch==(\S+)$", (ROOT / "Makefile").read_text(), re.M)
    return {**found, "torch": torch[1]} if torch else found


def exact_on_pinned_stack(what: str, recorded: dict[str, str] | None = None) -> None:
    """Skip the calling test, saying why, when the stack here is not the one `recorded` (default:
    the pinned one): `what` is exact only there, and test_committed_rates guards the rates anywhere."""
    recorded = pinned_versions() if recorded is None else recorded
    if moved := differences(recorded):
        pytest.skip(
            f"{what}: exact only on {describe(recorded)} ({'; '.join(moved)}); `make setup` installs those, "
            f"and tests/evaluation/test_committed_rates.py checks the committed rates on {describe(stack_versions())}"
        )
