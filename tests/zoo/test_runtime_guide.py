"""The `RUNTIME.md` an export writes: followed with NumPy and onnxruntime alone, as a C++ runtime would
follow it, on a recorded episode, it takes the moves the package's filter takes."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
import onnxruntime  # noqa: E402

import dcbf_zoo  # noqa: E402
from dcbf_zoo.control import DoNothing  # noqa: E402
from dcbf_zoo.runtime import FilterConfig, SafetyFilter  # noqa: E402
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode  # noqa: E402
from dcbf_zoo.zoo import export_onnx as exporting  # noqa: E402

NEAR_TIE = 1e-5
"""|ΔB_global| below which two moves are a near-tie the backends' float order may decide either way."""


class GuideStep:
    """The step of RUNTIME.md, written from its text: the settings the guide states, the graph it names."""

    def __init__(self, folder, settings: dict) -> None:
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(str(folder / "barrier.onnx"), options, providers=["CPUExecutionProvider"])
        self.names = {i.name for i in self.session.get_inputs()}
        self.s = settings
        self.window = None

    def candidates(self, u):
        d, lengths, longest = self.s["directions"], self.s["lengths"], self.s["max_step"]
        h = math.atan2(u[1], u[0]) if u.any() else 0.0
        grid = [(math.cos(h + 2 * math.pi * k / d) * longest * j / lengths, math.sin(h + 2 * math.pi * k / d) * longest * j / lengths)
                for k in range(d) for j in range(1, lengths + 1)]
        return np.array([u, (0.0, 0.0), *grid])

    def b_global(self, r, moves, which, sizes, push):
        hist = np.ascontiguousarray(self.window[:, which].transpose(1, 0, 2))
        origin = hist[:, 0, :2].copy()
        hist[:, :, :2] -= origin[:, None]
        feeds = {"history": hist, "robot": (r + moves[None] - origin[:, None]).astype(np.float32)}
        if "geometry" in self.names:
            feeds["geometry"] = np.column_stack([sizes[which], np.full(len(which), push)]).astype(np.float32)
        if "reference" in self.names:
            feeds["reference"] = (r - origin).astype(np.float32)
        return self.session.run(["b"], feeds)[0].astype(np.float64).min(axis=0)

    def step(self, r, objects, u_nom, sizes, push):
        s, state = self.s, objects.astype(np.float32)
        self.window = np.repeat(state[None], s["T"], axis=0) if self.window is None else np.concatenate([self.window[1:], state[None]])
        w = self.window
        near = np.hypot(w[-1, :, 0] - r[0], w[-1, :, 1] - r[1]) <= s["radius"]
        d = w - w[0]
        moved = np.hypot(d[..., 0], d[..., 1]).max(axis=0) > s["motion"]
        tilted = np.abs(d[..., 3]).max(axis=0) > math.radians(s["tilt_deg"])
        which = np.flatnonzero(near | moved | tilted)
        length = math.hypot(*u_nom)
        u = u_nom * min(1.0, s["max_step"] / max(length, 1e-12))
        if not len(which):
            return u, None
        moves = self.candidates(u)
        b = self.b_global(r, moves, which, sizes, push)
        if b[0] >= s["margin"]:
            return u, b[0]
        distance = np.sqrt(((moves - u) ** 2).sum(axis=1))
        safe = np.flatnonzero(b >= s["margin"])
        if len(safe):
            nearest = distance[safe].min()
            if s["ties"] == "grid":
                pick = min((k for k in safe if distance[k] == nearest))
            else:
                pick = max((k for k in safe if distance[k] <= nearest + 1e-9), key=lambda k: (b[k], -distance[k], -k))
        elif s["fallback"] == "no-retreat":
            pick = max((k for k in range(len(b)) if distance[k] <= math.hypot(*u) + 1e-9), key=lambda k: (b[k], -distance[k], -k))
        else:
            pick = max(range(len(b)), key=lambda k: (b[k], -k) if s["ties"] == "grid" else (b[k], -distance[k], -k))
        return moves[pick], b[pick]


def settings_of(guide: str, barrier) -> dict:
    """The numbers the guide states, checked against the card's: the test reads what a deployer reads."""
    record = barrier.record
    defaults = FilterConfig.from_card(record.filter_defaults).__dict__  # the card's, then the filter's defaults
    s = {
        "T": barrier.config.history, "radius": defaults["radius"], "motion": defaults["motion_tolerance"], "tilt_deg": defaults["tilt_tolerance_deg"],
        "margin": defaults["margin"], "max_step": defaults["max_step"], "lengths": defaults["lengths"],
        "directions": defaults["candidates"] // defaults["lengths"], "ties": defaults["ties"], "fallback": defaults["fallback"],
    }
    for phrase in (f"T = {s['T']} states", f"within {s['radius']:g} m of r", f"farther than {s['motion']:g} m",
                   f"B_global(u) >= {s['margin']:g}", f"{s['directions']} headings x {s['lengths']} lengths",
                   f"every {1e3 * record.envelope['control_period']:g} ms"):
        assert phrase in guide, phrase
    assert ("of exactly equal distance" in guide) == (s["ties"] == "grid")
    assert ("|c - u| <= |u|" in guide) == (s["fallback"] == "no-retreat")
    return s


@pytest.mark.parametrize("name, heading", [("recommended", 200.0), ("bottles4-initial", 35.0)])
def test_the_guide_followed_outside_the_package_takes_the_filters_moves(tmp_path, name, heading):
    barrier = dcbf_zoo.load_barrier(name)
    exporting.export_onnx(name, tmp_path, samples=200)
    guide = (tmp_path / "RUNTIME.md").read_text()
    manifest = json.loads((tmp_path / "export.json").read_text())
    assert manifest["guide"] == "RUNTIME.md" and "## Before loading the graphs" in guide
    assert manifest["filter_defaults"] == barrier.record.filter_defaults and manifest["envelope"] == barrier.record.envelope  # what the guide says it carries
    follower = GuideStep(tmp_path, settings_of(guide, barrier))
    config = SceneConfig(n_objects=12, heading=(heading, heading))
    spec, task = make_episode(config, 3)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    safety, nominal = SafetyFilter(barrier, backend="onnxruntime"), DoNothing()
    refused = 0
    for _ in range(80):
        o = world.observation(task.goal)
        u_nom = nominal.act(o)
        u, info = safety.step(o["robot"], o["objects"], u_nom, sizes=o["object_sizes"], push_height=o["push_height"])
        mine, b_mine = follower.step(o["robot"], o["objects"], u_nom, o["object_sizes"], o["push_height"])
        if not np.allclose(u, mine, atol=1e-12):  # only a near-tie, which float order decides
            assert abs(info["b_global"] - b_mine) <= NEAR_TIE, (u, mine, info["b_global"], b_mine)
        refused += not info["nominal_kept"]
        world.step(u)
    assert refused >= 3  # the refused path was followed too
