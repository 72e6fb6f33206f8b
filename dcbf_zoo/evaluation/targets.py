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
            best = max(((cc["safe_and_reach"], label(cc["method"])) for cc in cells if cc["objects"] == n and cc["method"] in others), default=None)
            if best is None:  # a run of this barrier alone: the baselines' half of the target is not measured here
                notes.append(
                    f"{n} bottles: safe-and-reach {100 * c['safe_and_reach']:.0f}% (target ≥ {100 * target:.0f}%; no baseline in this run) — "
                    + ("met." if c["safe_and_reach"] >= target else "not met.")
                )
                continue
            notes.append(
                f"{n} bottles: safe-and-reach {100 * c['safe_and_reach']:.0f}% (target ≥ {100 * target:.0f}%, and above every baseline: "
                f"best other {best[1]} {100 * best[0]:.0f}%) — "
                + ("met." if c["safe_and_reach"] >= target and c["safe_and_reach"] > best[0] else "not met.")
            )
    notes += shortfalls(method, mine, cells, others)
    return notes


def shortfalls(method: str, mine: dict[int, dict[str, Any]], cells: list[dict[str, Any]], others: list[str]) -> list[str]:
    """Where a target is missed, what the measurements say about it."""
    out = []
    for n in (4, 10):
        c = mine.get(n)
        if c and c["safe"] < 1.0:
            unsafe = round((1 - c["safe"]) * c["episodes"])
            out.append(
                f"Short at {n} bottles: {unsafe} of {c['episodes']} episodes tipped a bottle past 15° "
                f"(mean peak {c['max_tilt_unsafe']:.1f}°)."
            )
    for n, c in sorted(mine.items()):
        rivals = [cc for cc in cells if cc["objects"] == n and cc["method"] in others and cc["safe_and_reach"] >= c["safe_and_reach"]]
        for r in rivals:
            lo, hi = c["safe_and_reach_ci"], r["safe_and_reach_ci"]
            overlap = "overlap" if lo[1] >= hi[0] and hi[1] >= lo[0] else "do not overlap"
            out.append(
                f"Short at {n} bottles: {label(r['method'])} reaches {100 * r['safe_and_reach']:.0f}% safe-and-reach against "
                f"{100 * c['safe_and_reach']:.0f}% here; the 95% intervals ([{100 * hi[0]:.0f}–{100 * hi[1]:.0f}] and "
                f"[{100 * lo[0]:.0f}–{100 * lo[1]:.0f}], {c['episodes']} tasks) {overlap}."
            )
    for n in (4, 10, 20, 40):
        c = mine.get(n)
        if c and c["safe_and_reach"] < (0.9 if n <= 10 else 0.75):
            why = (
                f"Short at {n} bottles: {100 * (1 - c['safe']):.0f}% of episodes tipped a bottle (mean peak tilt "
                f"{c['max_tilt_unsafe']:.1f}°) and {100 * c['stall']:.0f}% stalled short of the goal"
            )
            oracle = [cc for cc in cells if cc["objects"] == n and cc["method"] == ORACLE]
            if oracle:
                why += (
                    f"; the physics oracle with the same nominal controller, candidates and stand-still look-ahead is "
                    f"safe-and-reach in {100 * oracle[0]['safe_and_reach']:.0f}%, so what remains is the barrier's error "
                    "near its boundary, not the filter's search"
                )
            out.append(why + ".")
    return out
