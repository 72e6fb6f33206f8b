"""Pictures of an explained episode: B over time against the margin, and the value map at one step.

`plot_story` draws, over the episode's time, B_global of the nominal move and of the move the
filter chose against its margin (frozen spells shaded, fallbacks ticked, tips as red lines),
and below it the binding object of every step, the objects that tipped in red. `plot_step_map`
draws B_global around the robot at one step, from the objects the filter evaluated there
(`value_map.value_map`, the picture of `dcbf value-map`), with the step's candidate fan
coloured by B, the binding object outlined, and the objects moving beyond the robot's reach (not
asked about, `runtime.reach`) edged in orange.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dcbf_zoo.evaluation.explain import Story, Summary
from dcbf_zoo.evaluation.value_map import value_map

B_COLOURS = ((0.84, 0.15, 0.16), (0.98, 0.80, 0.20), (0.17, 0.63, 0.17))
"""Red below the margin, yellow at it, green above: the fan's colours in every picture."""
B_SPAN = 0.02
"""B this far from the margin is drawn fully red or fully green."""
FAN_SCALE = 8.0
"""The value map draws the candidate moves this many times their length."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".svg", ".pdf")
"""A picture named with one of these is written in that format; any other name gets .png added."""


def picture_file(out: str | Path) -> Path:
    """The file a picture named `out` is written to: `out` itself when it ends in an image suffix
    (IMAGE_SUFFIXES), else `out` with .png added (`story` -> `story.png`, `story.v2` -> `story.v2.png`)."""
    out = Path(out)
    return out if out.suffix.lower() in IMAGE_SUFFIXES else out.with_name(out.name + ".png")


def _save(fig, out: str | Path) -> Path:
    """Write `fig` to `picture_file(out)` and return that path: the one written."""
    out = picture_file(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, format=out.suffix[1:].lower())
    return out


def b_colours(b: np.ndarray, margin: float, span: float = B_SPAN) -> np.ndarray:
    """(C,) barrier values -> (C, 3) RGB in [0, 1]: red below the margin, through yellow at it, to green above."""
    x = np.clip((np.asarray(b, dtype=np.float64) - margin) / span, -1.0, 1.0)
    x = np.where(np.isfinite(x), x, 1.0)
    low, mid, high = (np.array(c) for c in B_COLOURS)
    below = mid + (low - mid) * (-x[:, None])
    above = mid + (high - mid) * x[:, None]
    return np.where(x[:, None] < 0, below, above)


def _finite(values: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(values), values, np.nan)


def plot_story(summary: Summary, out: str | Path) -> Path:
    """B of the nominal and of the chosen move against the margin (top), the binding object (bottom);
    returns the file written (`picture_file(out)`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    story = summary.story
    t = np.arange(story.steps) * story.period
    b_nominal, b_chosen = _finite(story.column("b_nominal")), _finite(story.column("b_global"))
    binding = story.column("binding_object", missing=-1)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 5.6), sharex=True, gridspec_kw={"height_ratios": (2.2, 1.0)})
    top.plot(t, b_nominal, color="#888888", linewidth=1.0, label="B of the nominal move")
    top.plot(t, b_chosen, color="#1f5fbf", linewidth=1.4, label="B of the chosen move")
    top.axhline(story.margin, color="k", linestyle="--", linewidth=1.0, label=f"margin {story.margin:g}")
    for k, spell in enumerate(summary.spells):
        top.axvspan(spell.start * story.period, (spell.start + spell.length) * story.period, color="#7fb3ff", alpha=0.25, label="frozen" if k == 0 else None)
    fallback = np.flatnonzero([bool(info.get("fallback")) for info in story.infos])
    if len(fallback):
        top.plot(t[fallback], b_chosen[fallback], "v", color="#ff7f0e", markersize=4, linestyle="", label="fallback")
    tipped = {tip.obj for tip in summary.tips}
    for k, tip in enumerate(summary.tips):
        for ax in (top, bottom):
            ax.axvline(tip.state * story.period, color="#d62728", linewidth=1.2, label="tip" if k == 0 and ax is top else None)
        top.annotate(f"object {tip.obj} tips", (tip.state * story.period, story.margin), color="#d62728", fontsize=7, rotation=90, va="bottom", ha="right")
    _limits(top, np.r_[b_nominal, b_chosen], story.margin)
    top.set_ylabel("B_global")
    top.legend(loc="upper right", fontsize=7, ncol=3)
    top.set_title(story.title, fontsize=9)
    evaluated = binding >= 0
    colours = np.where(np.isin(binding, list(tipped)), "#d62728", "#1f5fbf")
    bottom.scatter(t[evaluated], binding[evaluated], s=6, c=colours[evaluated])
    bottom.set_ylabel("binding object")
    bottom.set_xlabel("time (s)")
    bottom.set_xlim(0, max(t[-1] if len(t) else 0.0, story.period))
    fig.tight_layout()
    out = _save(fig, out)
    plt.close(fig)
    return out


def _limits(ax, values: np.ndarray, margin: float) -> None:
    """Limits that show the margin and the curves, though B in free space is much larger than near it."""
    finite = values[np.isfinite(values)]
    if not len(finite):
        return
    low, high = float(np.min(finite)), float(np.percentile(finite, 95))
    pad = 0.1 * max(high - low, 0.02)
    ax.set_ylim(min(low, margin) - pad, max(high, margin) + pad)


def step_window(story: Story, step: int, history: int) -> np.ndarray:
    """(history, N, 4) the objects' states up to `step`, the first repeated where the episode is younger."""
    window = story.objects[max(0, step - history + 1) : step + 1]
    if len(window) < history:
        window = np.concatenate([np.repeat(window[:1], history - len(window), axis=0), window])
    return window


def plot_step_map(story: Story, barrier, step: int, out: str | Path, extent: float = 0.6, grid: int = 81) -> Path:
    """B_global of the robot at each point of an `extent`-wide square around where it stood at
    `step`, from the objects the filter evaluated there, with the step's candidates (where each
    would take the robot, coloured by its B) and the binding object outlined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    if not 0 <= step < story.steps:
        raise ValueError(f"step {step}: the episode has steps 0 to {story.steps - 1}")
    info, robot = story.infos[step], story.robot[step]
    evaluated = np.asarray(info.get("evaluated", ()), dtype=np.int64)
    whose = f"the {len(evaluated)} evaluated objects" + (f", {len(info['out_of_reach'])} out of reach" if len(info.get("out_of_reach", ())) else "")
    if len(evaluated) == 0:  # nothing near or moving: the map of them all says how far the robot was from any
        evaluated, whose = np.arange(story.objects.shape[1]), "every object (the filter evaluated none here)"
    window = step_window(story, step, barrier.config.history)[:, evaluated].copy()
    window[:, :, :2] -= robot  # centred on the robot: the barrier sees objects relative to themselves
    geometry = _geometry(story, barrier, evaluated)
    xs, ys, values = value_map(barrier, window, (extent, extent), grid=grid, geometry=geometry)
    xs, ys = xs + robot[0], ys + robot[1]
    fig, ax = plt.subplots(figsize=(6.0, 5.2))
    limit = float(np.nanmax(np.abs(values[np.isfinite(values)]))) if np.any(np.isfinite(values)) else 1.0
    image = ax.pcolormesh(xs, ys, values, cmap="RdBu", vmin=-limit, vmax=limit, shading="auto")
    if np.any(np.isfinite(values)) and np.nanmin(values) < story.margin < np.nanmax(values):
        ax.contour(xs, ys, values, levels=[story.margin], colors="k", linewidths=1.0)
    radius = story.sizes[:, 0] if story.sizes is not None else np.full(story.objects.shape[1], 0.05)
    binding = int(info.get("binding_object", -1))
    set_aside = set(np.asarray(info.get("out_of_reach_moving", ()), dtype=np.int64).tolist())
    for i, (x, y, _, _) in enumerate(story.objects[step]):
        seen = i in set(evaluated.tolist())
        edge = "k" if seen else "#ff8c00" if i in set_aside else "#999999"  # orange: moving, beyond reach, not asked about
        ax.add_patch(Circle((x, y), radius[i], fill=False, edgecolor=edge, linewidth=0.7, linestyle="-" if seen else ":"))
    if binding >= 0:
        ring = Circle(story.objects[step, binding, :2], radius[binding] + 0.012, fill=False, edgecolor="#ffd400", linewidth=2.2)
        ring.set_label(f"binding object {binding}")
        ax.add_patch(ring)
    if "candidates" in info:  # moves of a centimetre: drawn FAN_SCALE times longer to be seen
        c = info["candidates"] * FAN_SCALE
        ax.quiver(
            np.full(len(c), robot[0]), np.full(len(c), robot[1]), c[:, 0], c[:, 1], color=b_colours(info["candidate_b"], story.margin),
            angles="xy", scale_units="xy", scale=1.0, width=0.004, zorder=3,
        )
        ax.plot(*(robot + FAN_SCALE * story.chosen[step]), "o", markerfacecolor="none", markeredgecolor="#00c000", markersize=8, label="chosen move")
    ax.plot(*(robot + FAN_SCALE * story.nominal[step]), "x", color="#d000a0", label=f"nominal move (moves drawn {FAN_SCALE:g}x)")
    ax.plot(*robot, "+", color="k", markersize=10, label="robot")
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_aspect("equal")
    ax.set_xlabel("end-effector x (m)")
    ax.set_ylabel("end-effector y (m)")
    ax.set_title(f"{story.title}\nstep {step} ({step * story.period:.2f} s): B_global of {whose} (black: the margin)", fontsize=8)
    ax.legend(loc="lower left", fontsize=7)
    fig.colorbar(image, ax=ax, shrink=0.8, label="B_global")
    fig.tight_layout()
    out = _save(fig, out)
    plt.close(fig)
    return out


def _geometry(story: Story, barrier, evaluated: np.ndarray) -> np.ndarray | None:
    """(M, 3) radius, height and push height of the evaluated objects, for a barrier that reads them."""
    if not getattr(barrier.config, "uses_geometry", False):
        return None
    if story.sizes is None or story.push_height is None:
        raise ValueError(f"{story.title}: the barrier reads the objects' geometry, and these steps carry no sizes or push height")
    sizes = story.sizes[evaluated]
    return np.column_stack([sizes, np.full(len(sizes), story.push_height)]).astype(np.float32)
