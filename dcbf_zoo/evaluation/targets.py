"""The benchmark targets (issue: the paper's claims) checked against the measured cells."""

from __future__ import annotations

from typing import Any

from dcbf_zoo.evaluation.benchmark import BASELINES, INITIAL, ORACLE, label


def card_notes(method: str, cells: list[dict[str, Any]]) -> list[str]:
    """One line per target: met or not, with the numbers that decide it."""
    mine = {c["objects"]: c for c in cells if c["method"] == method}
    others = [m for m in {c["method"] for c in cells} if m in (*BASELINES, INITIAL) and m != method]
    notes = []
    for n in (4, 10):
        if n in mine:
            c = mine[n]
            notes.append(
                f"{n} bottles: safe in {100 * c['safe']:.0f}% of episodes (target: every episode) — "
                + ("met." if c["safe"] == 1.0 else "not met.")
            )
    for n, target in ((4, 0.9), (10, 0.9), (20, 0.75), (40, 0.75)):
        if n in mine:
            c = mine[n]
            best = max((cc["safe_and_reach"], label(cc["method"])) for cc in cells if cc["objects"] == n and cc["method"] in others)
            notes.append(
                f"{n} bottles: safe-and-reach {100 * c['safe_and_reach']:.0f}% (target ≥ {100 * target:.0f}%, and above every baseline: "
                f"best other {best[1]} {100 * best[0]:.0f}%) — "
                + ("met." if c["safe_and_reach"] >= target and c["safe_and_reach"] > best[0] else "not met.")
            )
    short = [n for n in (4, 10, 20, 40) if n in mine and (mine[n]["safe_and_reach"] < (0.9 if n <= 10 else 0.75))]
    if short:
        n = max(short)
        c = mine[n]
        why = (
            f"Where it falls short, from the measurements: at {n} bottles {100 * (1 - c['safe']):.0f}% of episodes tipped "
            f"a bottle (mean peak tilt {c['max_tilt_unsafe']:.1f}°) and {100 * c['stall']:.0f}% stalled short of the goal"
        )
        oracle = {cc["objects"]: cc for cc in cells if cc["method"] == ORACLE}
        if n in oracle:
            why += (
                f"; the physics oracle with the same nominal controller, candidates and stand-still look-ahead is safe in "
                f"{100 * oracle[n]['safe']:.0f}% and safe-and-reach in {100 * oracle[n]['safe_and_reach']:.0f}%, so what "
                "remains is the barrier's error near its boundary, not the filter's search"
            )
        notes.append(why + ".")
    return notes
