"""The tipping table: one bottle pushed slowly at several heights and frictions.

Prints, per case, the quasi-static prediction (tip iff mu > r / h) beside what MuJoCo did.

    python benchmarks/tipping_table.py
"""

from __future__ import annotations

from dcbf_zoo.sim.probes import push_single_bottle

FRICTIONS = (0.2, 0.3, 0.45, 0.55, 0.7, 0.9)
HEIGHTS = (0.05, 0.08, 0.10, 0.12, 0.15, 0.18)


def main() -> None:
    print("| mu | push height (m) | r/h | predicted | observed | max tilt (deg) | base slide (m) |")
    print("|---|---|---|---|---|---|---|")
    agree = total = 0
    for h in HEIGHTS:
        for mu in FRICTIONS:
            o = push_single_bottle(mu, h)
            total += 1
            agree += o.observed == o.predicted
            near = " (near boundary)" if abs(mu - o.critical_friction) < 0.1 else ""
            print(
                f"| {mu:.2f} | {h:.2f} | {o.critical_friction:.2f} | {o.predicted}{near} | {o.observed} | "
                f"{o.max_tilt_deg:.1f} | {o.slide:.3f} |"
            )
    print(f"\nagreement: {agree}/{total}")


if __name__ == "__main__":
    main()
