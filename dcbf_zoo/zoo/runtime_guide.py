"""`RUNTIME.md`, written beside exported graphs: what a runtime outside dcbf_zoo does around them.

The graphs answer B for object histories and robot positions; the filter's step around them (which
objects to ask about, the inputs' frame, the candidate grid, the choice) is the caller's in C++ or
any other language. The guide states it for one barrier, with that barrier's own numbers (its
history length and period, features, frame, and the filter settings its card publishes), as
`runtime.SafetyFilter` takes a step at the barrier's own period on exact, complete states. A test
(`tests/zoo/test_runtime_guide.py`) follows it with NumPy and onnxruntime alone and takes the
filter's decisions on a recorded episode.
"""

from __future__ import annotations

from dcbf_zoo.barriers.onnx_graphs import OPSET, encoding_width
from dcbf_zoo.runtime.candidates import NEAR
from dcbf_zoo.runtime.envelope import Envelope
from dcbf_zoo.runtime.filter import FilterConfig
from dcbf_zoo.runtime.reach import Reach

GUIDE = "RUNTIME.md"

_CHOICE = {
    "grid": "the nearest u (|c - u|); of exactly equal distance, the first in the list",
    "barrier": (
        "the one of largest B_global among those within {near:g} m of the nearest distance to u (|c - u|); of equal B_global,"
        " the nearest u, then the first in the list"
    ),
}
_FALLBACKS = {
    ("safest", "grid"): "the candidate of largest B_global (of equal B_global, the first in the list)",
    ("safest", "barrier"): "the candidate of largest B_global (of equal B_global, the nearest u, then the first)",
    "no-retreat": (
        "the candidate of largest B_global among those c with |c - u| <= |u| + {near:g} m (none of them leaves the robot farther"
        " from where u would take it than standing still; the zero move is one); of equal B_global, the nearest u, then the first"
    ),
}


def runtime_guide(barrier) -> str:
    """The guide (Markdown) for a loaded barrier: its config, envelope and filter defaults."""
    record, config = barrier.record, barrier.config
    settings = FilterConfig.from_card(record.filter_defaults)
    envelope = Envelope.from_dict(record.envelope)
    lines = _before(record.name) + _states(settings, envelope, config.history, config.uses_geometry) + _inputs(settings, config)
    lines += _move(settings) + _left(settings)
    return "\n".join(lines)


def _before(name: str) -> list[str]:
    """What the graphs are, and what to check before loading them."""
    return [
        f"# {name}: running the exported graphs outside dcbf_zoo",
        "",
        f"`encode.onnx`, `score.onnx` and `barrier.onnx` (ONNX opset {OPSET}, float32 in and out) answer the barrier B for",
        "object histories and robot positions: B >= 0 is safe. What follows is the rest of a filter step, as",
        "`dcbf_zoo.runtime.SafetyFilter` takes it at this barrier's own period on exact states of every object,",
        "with the settings this barrier's card publishes. Written by `dcbf export-onnx`; the numbers are this barrier's.",
        "",
        "## Before loading the graphs",
        "",
        "`export.json` lists every file of this folder with its sha256 and carries the card's filter settings",
        "(`filter_defaults`: the margin, the choice rules and the rest below) and its envelope (`envelope`); each graph's",
        "metadata (`dcbf.*`) carries the same record, with this export's `export_id`. Check every file against its",
        "checksum, and refuse a file that is a link, a graph of another `name`, `weights_sha256` or `export_id`, a graph",
        "with external data, or one with operators outside the standard domain: `load_onnx_barrier` in",
        "`dcbf_zoo.barriers.modeling_onnx` does, and a `SafetyFilter` made on what it loads takes these settings and envelope.",
        "",
    ]


def _states(settings: FilterConfig, envelope: Envelope, t: int, geometry: bool) -> list[str]:
    """Each step's states and which objects are asked about."""
    period = envelope.control_period
    reach = Reach.of(settings.max_step, None if envelope.radius is None else envelope.radius[1])
    radius = "r_i its radius" if geometry else f"r_i = {reach.object_radius:g} m, the largest radius of the envelope, for every object"
    return [
        "## Each step's states",
        "",
        f"- Call the filter every {1e3 * period:g} ms (the barrier's control period P). Each call gives the robot's",
        "  planar position r (m) and every object's state (x, y, z, tilt): position of its centre (m) and the angle of its",
        "  axis from the vertical (rad, >= 0), world frame, z up.",
        f"- Keep each object's last T = {t} states, oldest first, in float64 (rounded to float32 only once each object's",
        "  frame is subtracted, below: a float32 9 km from the world's origin is off by half a millimetre). At an episode's",
        "  first step, the window is T copies of the first state; each later step drops the oldest and appends the newest.",
        "",
        "## Which objects are asked",
        "",
        f"An object is evaluated when its newest planar position lies within {settings.radius:g} m of r, or when some",
        f"state of its window lies farther than {settings.motion_tolerance:g} m (planar) from the window's oldest, or",
        f"its tilt differs from the oldest's by more than {settings.tilt_tolerance_deg:g} deg. A moving object beyond the",
        f"radius is evaluated only while within reach: |o - r| - r_i - {reach.ee_radius:g} <= {reach.distance:g} m ({radius}; its surface within",
        "what the robot can travel over the barrier's horizon, `dcbf_zoo.runtime.reach`). None evaluated: the move is u (below).",
        "",
    ]


def _inputs(settings: FilterConfig, config) -> list[str]:
    """The graphs' inputs, per evaluated object, and their outputs."""
    canonical, geometry = config.canonical, config.uses_geometry
    judged = "r + u" if settings.lead == 0 else f"r + {1 + settings.lead:g} u"
    inputs = ["history"] + (["geometry"] if geometry else []) + (["reference"] if canonical else [])
    lines = [
        "## The graphs' inputs, per evaluated object (M of them)",
        "",
        "With (x0, y0) the object's oldest planar position in its window (float64: every input below is computed in float64",
        "and only then cast to float32, as `dcbf_zoo.barriers.inference.object_frames` does):",
        "",
        "- `history` (M, T, 4): the window with x0, y0 subtracted from every planar position (z and tilt as they are).",
    ]
    if geometry:
        lines.append("- `geometry` (M, 3): the object's radius and height (m) and the pusher's contact height above the table (m).")
    if canonical:
        lines.append("- `reference` (M, 2): r - (x0, y0), the robot now in the object's coordinates (the graphs turn the frame to it).")
    lines += [
        f"- `robot` (M, C, 2): for each of the C moves u judged, {judged} - (x0, y0).",
        "",
        f"`barrier.onnx` takes {', '.join(f'`{n}`' for n in inputs)} and `robot`, and gives `b` (M, C) and `encoding`",
        f"(M, {encoding_width(config)}); `score.onnx` takes that `encoding` and another `robot` (M, C', 2) and gives `b` (M, C'), for",
        f"more moves at the same step; `encode.onnx` gives the encoding alone. B_global(u) is the minimum of `b` over the M objects.",
        "",
    ]
    return lines


def _move(settings: FilterConfig) -> list[str]:
    """The move: u kept, the candidates, the choice and the fallback."""
    directions = settings.candidates // settings.lengths
    fallback = _FALLBACKS.get(settings.fallback) or _FALLBACKS[(settings.fallback, settings.ties)]
    fallback, choice = fallback.format(near=NEAR), _CHOICE[settings.ties].format(near=NEAR)
    return [
        "## The move",
        "",
        f"1. u = u_nom, scaled down to {settings.max_step:g} m when longer.",
        f"2. Keep u when B_global(u) >= {settings.margin:g} (the margin).",
        f"3. Otherwise judge the candidates: u, the zero move, then {directions} headings x {settings.lengths} lengths, heading-major: heading",
        f"   h + 2 pi k / {directions} (k = 0 .. {directions - 1}; h the heading of u, atan2(u_y, u_x), 0 for the zero move), length",
        f"   {settings.max_step:g} j / {settings.lengths} (j = 1 .. {settings.lengths}): {settings.candidates + 2} moves.",
        f"4. Among the candidates with B_global >= {settings.margin:g} (the safe ones), take {choice}.",
        f"5. No safe candidate: the step falls back to {fallback}.",
        "6. An input that is not finite, or a B that is not, gives the zero move.",
        "",
    ]


def _left(settings: FilterConfig) -> list[str]:
    """What dcbf_zoo's Python filter does beyond the guide."""
    return [
        "## Left to dcbf_zoo's Python filter",
        "",
        "Calls at another period than P (the filter keeps its windows at P from time-stamped states and judges",
        "u P / p of travel), objects missing from an observation, measured noise on the states (it then looks for motion",
        f"above the noise and reads objects at rest along a fitted line), the envelope's warnings (speed, sizes, push",
        "height, noise: the card's `envelope`), and scoring the candidates nearest u first in batches (the same choice,",
        "fewer moves scored). `SafetyFilter(load_barrier(...), backend=\"onnxruntime\")` is the reference; a step's",
        "`info` shows what it decided and why. The simplest step is one `barrier.onnx` call with all",
        f"{settings.candidates + 2} moves, u first; cheaper, score u alone (or with its nearest candidates) and the rest with",
        "`score.onnx` only when u is refused.",
        "",
        "## Without ONNX",
        "",
        "`weights.safetensors` is the barrier's tensors (its card's weights file, byte for byte: its sha256 is",
        "`weights_sha256`), and export.json's `reach` the reach rule's numbers. The C++ library in `native/` of the dcbf_zoo",
        "repository (C++17, the standard library only) opens this folder, checks every checksum itself, and runs the whole",
        "step above and the rest of the Python filter's but its noise meter and envelope warnings (`native/include/dcbf_native.h`).",
        "",
    ]
