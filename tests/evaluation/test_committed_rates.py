"""The statistical guard of the shipped numbers: each committed rate lies inside the interval of a
rerun here, whatever MuJoCo, torch and NumPy are installed (the exact tests skip off the pinned
stack; this one never does)."""

import json
from pathlib import Path

from dcbf_zoo._version import describe, stack_versions
from dcbf_zoo.evaluation.reproduce import check_rates

SHIPPED = Path(__file__).resolve().parents[2] / "docs" / "rates" / "paper"


def test_every_committed_rate_at_4_and_10_bottles_holds_in_a_rerun(tmp_path):
    # every committed method but the oracle, 15 of the 100 tasks per cell (~25 s); the full check
    # over 4-40 bottles is `python benchmarks/rates.py committed`
    checks = check_rates(SHIPPED, tmp_path, counts=(4, 10), episodes=15, workers=1)
    assert {c.method for c in checks} >= {"do_nothing", "backstep", "apf", "initial"}
    moved = [c.describe() for c in checks if not c.inside]
    assert not moved, f"committed rates that moved on {describe(stack_versions())}:\n" + "\n".join(moved)


def test_a_rate_that_moved_is_named(tmp_path):
    committed = tmp_path / "committed"
    committed.mkdir()
    rows = [json.loads(line) for line in (SHIPPED / "results.jsonl").read_text().splitlines()]
    doctored = [{**r, "safe": True} if r["method"] == "do_nothing" else r for r in rows if r["method"] in ("do_nothing", "apf")]
    (committed / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in doctored))
    checks = check_rates(committed, tmp_path / "rerun", counts=(4,), episodes=20, workers=1)
    moved = [c for c in checks if not c.inside]
    # Do Nothing tips a bottle in about half of the 4-bottle tasks: a committed 100% safe cannot hold
    assert ("do_nothing", "safe") in [(c.method, c.metric) for c in moved] and {c.method for c in moved} == {"do_nothing"}
    safe = next(c for c in moved if c.metric == "safe")
    assert "do_nothing at 4: safe committed 100%" in safe.describe() and "OUTSIDE" in safe.describe()
