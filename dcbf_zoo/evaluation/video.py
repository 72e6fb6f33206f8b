"""`dcbf render`: videos of pushing through clutter, from a benchmark task or a stored episode.

A video is a row of panels, one per `Track` (an episode's MuJoCo states, replayed exactly with
`ClutterWorld.set_state`), drawn by `dcbf_zoo.sim.render` and labelled with the time, the largest
tilt so far (red once a bottle passed 15 deg) and, behind a filter, how many moves it rejected:
on a step where it rejected the nominal move, that move is drawn as a magenta arrow and the move
it chose instead as a green one (both 20x their length). With the candidate fan on
(`task_tracks(..., fan=True)`, `dcbf render --fan`, `dcbf demo --video ... --fan`) every step
also shows each candidate the filter scored, coloured by its B (red below the margin, yellow at
it, green above; `explain_plot.b_colours`), and the object that bound its choice outlined in
yellow; a step that kept the nominal move scored only that move. A benchmark task gives two panels, Do
Nothing and Do Nothing behind a published barrier, on the same seeded scene; a dataset episode
gives one. A panel whose episode ended holds its last frame.

Encoding is imageio's: MP4 (H.264) through the ffmpeg that the `imageio-ffmpeg` wheel carries,
GIF through Pillow (every other frame, for a README).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.evaluation.closed_loop import scene_filter
from dcbf_zoo.evaluation.explain import Story
from dcbf_zoo.evaluation.explain_plot import b_colours
from dcbf_zoo.rollout.episode import EpisodeResult, run_episode
from dcbf_zoo.runtime.explain import Explaining
from dcbf_zoo.runtime.wrappers import FilteredController
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.render import Arrow, Ring, WorldRenderer
from dcbf_zoo.sim.robots import make_world
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG, Task
from dcbf_zoo.zoo.load import load_barrier

REJECTED = (1.0, 0.1, 0.6, 1.0)
CHOSEN = (0.1, 0.8, 0.2, 1.0)
GIF_EVERY = 2
"""A GIF keeps every other frame: half the size, still smooth at 12.5 frames/s."""
MARK_FRAMES = 6
"""A rejection stays marked this many frames (0.24 s at 25 frames/s): one frame would flash unseen."""
BINDING = (1.0, 0.83, 0.0, 1.0)
FAN_WIDTH = 0.006


@dataclass
class Track:
    """One panel: an episode's states and, behind a filter, its verdicts."""

    title: str
    config: SceneConfig
    spec: SceneSpec
    task: Task | None
    states: np.ndarray
    """(T + 1, S) MuJoCo integration states, one per control step."""
    proposed: np.ndarray | None = None
    """(T, 2) the nominal moves the filter was asked about."""
    chosen: np.ndarray | None = None
    """(T, 2) the moves applied."""
    rejected: np.ndarray | None = None
    """(T,) whether the filter replaced the nominal move."""
    robot: np.ndarray | None = None
    """(T + 1, 2) end-effector positions (else read from the states when needed)."""
    outcome: str = ""
    """One line shown once the episode is over (reached, safe, ...)."""
    info: dict[str, Any] = field(default_factory=dict)
    pusher: str = "sphere"
    """The robot that pushed (`dcbf_zoo.sim.robots`): the states are its world's."""
    explained: list[dict[str, Any]] | None = None
    """(T) the filter's explained info of every step (`dcbf_zoo.runtime.explain`): draws the candidate fan."""
    margin: float = 0.0

    def __post_init__(self) -> None:
        self.states = np.asarray(self.states, dtype=np.float64)
        if self.states.ndim != 2 or len(self.states) < 1:
            raise ValueError(f"Track {self.title!r}: states of shape {self.states.shape}; expected (T + 1, S) with T >= 0")

    @property
    def n_frames(self) -> int:
        return len(self.states)

    def robot_at(self, t: int) -> np.ndarray:
        """(2,) the end effector's position at step t, from the stored positions or the state."""
        if self.robot is not None:
            return self.robot[t]
        world = make_world(self.pusher, self.spec, self.config)
        world.set_state(self.states[t])
        return world.robot_xy

    @property
    def n_rejected(self) -> int:
        return int(np.sum(self.rejected)) if self.rejected is not None else 0


# -- where tracks come from ---------------------------------------------------------------


class _Proposing:
    """A nominal controller that remembers what it proposed at every step."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.proposed = inner, inner.name, []

    def reset(self) -> None:
        self.inner.reset()
        self.proposed = []

    def act(self, observation) -> np.ndarray:
        u = np.asarray(self.inner.act(observation), dtype=np.float64)
        self.proposed.append(u)
        return u


class _Judged(FilteredController):
    """A FilteredController that keeps the filter's verdict of every step."""

    def reset(self) -> None:
        super().reset()
        self.kept: list[bool] = []

    def act(self, observation) -> np.ndarray:
        u = super().act(observation)
        self.kept.append(bool(self.last_info.get("nominal_kept", True)))
        return u


def outcome(result: EpisodeResult) -> str:
    tipped = int(np.sum(result.max_tilt_deg >= SAFETY_THRESHOLD_DEG))
    verdict = "safe" if result.safe else f"UNSAFE: {tipped} tipped"
    return f"{'reached' if result.reached else 'not reached'}, {verdict}"


def task_tracks(
    config: SceneConfig, seed: int, barrier: str, margin: float | None = None, robot: str = "sphere", fan: bool = False
) -> list[Track]:
    """Do Nothing, and Do Nothing behind the published `barrier` (at its card's margin unless
    `margin` is given), on the task of `seed`, pushed by `robot`; with `fan`, every filter step
    explained, to draw its candidates."""
    result, record = run_episode(config, seed, DoNothing(config.max_step), robot=robot)
    plain = Track("Do Nothing", config, record.spec, record.task, record.states, outcome=outcome(result), info={"result": result}, pusher=robot)
    settings = {} if margin is None else {"margin": margin}
    nominal = _Proposing(DoNothing(config.max_step))
    safety = scene_filter(load_barrier(barrier), config, **settings)
    explaining = Explaining(safety) if fan else None
    filtered = _Judged(nominal, explaining or safety, name="dcbf")
    result, record = run_episode(config, seed, filtered, robot=robot)
    behind = Track(
        f"filtered: {barrier}", config, record.spec, record.task, record.states,
        proposed=np.array(nominal.proposed).reshape(-1, 2), chosen=record.actions,
        rejected=~np.array(filtered.kept, dtype=bool), robot=record.robot, outcome=outcome(result), info={"result": result}, pusher=robot,
        explained=explaining.infos if explaining else None, margin=float(safety.config.margin),
    )
    return [plain, behind]


def story_track(story: Story) -> Track:
    """An explained episode (`dcbf explain`) of one of the package's scenes as a panel with its
    candidate fan; a story without MuJoCo states (a user's recording, an imported part) has none to draw."""
    scene = story.scene
    if scene.get("states") is None:
        raise ValueError(f"{story.title}: no MuJoCo states to replay (a user's recording or an imported part); a video needs a scene of the package's")
    kept = np.array([bool(info.get("nominal_kept", True)) for info in story.infos], dtype=bool)
    return Track(
        story.title, scene["config"], scene["spec"], scene["task"], scene["states"], proposed=story.nominal, chosen=story.chosen,
        rejected=~kept, robot=story.robot, outcome=outcome(story.result) if story.result is not None else "",
        pusher=scene.get("pusher", "sphere"), explained=story.infos, margin=story.margin,
    )


def dataset_track(dataset: str | Path, episode: int, part: str = "base", version: str | None = None) -> Track:
    """Episode `episode` of part `part` of a stored dataset, replayed from its saved MuJoCo states
    (its context rows, history only and stored without a state, left out)."""
    opened = open_dataset(dataset, version)
    stored = opened.part(part)
    stored.require_states("it cannot be replayed")
    if not 0 <= episode < stored.n_episodes:
        raise ValueError(f"episode {episode}: part {part} of {opened.root} has episodes 0 to {stored.n_episodes - 1}")
    states, tilt = _stored_steps(stored, episode)
    lead_states, lead_tilt, branched = _lead_in(opened, stored, episode)
    producer = stored.entry.get("producer", {})
    made_by = producer.get("name") or producer.get("type") or "?"
    tipped = int(np.sum(tilt.max(axis=0, initial=0.0) >= SAFETY_THRESHOLD_DEG))
    return Track(
        f"{opened.name}@{part} episode {episode} ({made_by}{branched})", stored.scene_config, stored.scene_spec(episode),
        stored.task(episode), np.concatenate([lead_states, states]),
        outcome=f"UNSAFE: {tipped} tipped" if tipped else "safe",
    )


def _stored_steps(stored, episode: int, stop: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """An episode's MuJoCo states and tilts (deg), from its first stored state to row `stop` (default: its end)."""
    rows = stored.episode_rows(episode)
    first = rows.start + stored.context_rows(episode)
    last = rows.stop if stop is None else stop
    return stored.sim_states(slice(first, last)), np.degrees(stored.objects(slice(first, last))[:, :, 3])


def _lead_in(opened, stored, episode: int) -> tuple[np.ndarray, np.ndarray, str]:
    """A refinement branch is a few steps from a state of an earlier episode: the states of that
    episode up to the branch point, so that the replay shows how the scene got there (none for
    an episode that is not a branch), and a phrase saying where it branched."""
    none = np.zeros((0, stored.state_size)), np.zeros((0, stored.n_objects)), ""
    if not stored.records_origins:
        return none
    origin_part, origin_step = stored.origin(episode)
    if origin_part < 0 or origin_part >= len(opened.parts) or opened.parts[origin_part].n_steps <= origin_step:
        return none
    source = opened.parts[origin_part]
    k = source.episode_of_row(origin_step)
    states, tilt = _stored_steps(source, k, stop=origin_step)
    at = len(states)
    return states, tilt, f", a branch from {source.id} episode {k} at its step {at}, shown from that episode's start"


# -- pictures -----------------------------------------------------------------------------


class _Panel:
    """Draws one track's frames: the world restored to each state, then its labels."""

    def __init__(self, track: Track, width: int, height: int) -> None:
        self.track = track
        self.world = make_world(track.pusher, track.spec, track.config)
        self.renderer = WorldRenderer(self.world, width, height, task=track.task)
        self.largest = 0.0
        self.rejected_so_far = 0

    def frame(self, t: int) -> np.ndarray:
        track = self.track
        last = t >= track.n_frames - 1
        t = min(t, track.n_frames - 1)
        self.world.set_state(track.states[t])
        tilt = float(np.degrees(self.world.tilts()).max(initial=0.0))
        self.largest = max(self.largest, tilt)
        arrows, rejected_now = [], False
        if track.rejected is not None:
            recent = np.flatnonzero(track.rejected[max(0, t - MARK_FRAMES + 1) : t + 1])
            if len(recent):  # the latest rejection within the last MARK_FRAMES steps, drawn where it happened
                k = max(0, t - MARK_FRAMES + 1) + int(recent[-1])
                rejected_now = True
                at = track.robot_at(k)
                arrows = [Arrow(at, track.proposed[k], REJECTED), Arrow(at, track.chosen[k], CHOSEN)]
            self.rejected_so_far = int(np.sum(track.rejected[: t + 1]))
        rings = []
        if track.explained is not None and t < len(track.explained):
            fan, rings = self._fan(t)
            arrows = fan + arrows  # the rejected and chosen moves drawn last, over the fan
        picture = self.renderer.render(arrows, rings)
        if rejected_now:
            picture = picture.copy()
            _border(picture, REJECTED)
        return self._label(picture, float(self.world.data.time), rejected_now, last)

    def _fan(self, t: int) -> tuple[list[Arrow], list[Ring]]:
        """Step t's candidates coloured by B, and its binding object outlined."""
        track, info = self.track, self.track.explained[t]
        if "candidates" not in info:
            return [], []
        at = track.robot_at(t)
        colours = b_colours(info["candidate_b"], track.margin)
        order = np.argsort(-np.hypot(info["candidates"][:, 0], info["candidates"][:, 1]))  # longest first: short ones stay on top
        fan = [Arrow(at, info["candidates"][k], (*colours[k], 1.0), width=FAN_WIDTH) for k in order]
        binding = int(info.get("binding_object", -1))
        if binding < 0:
            return fan, []
        x, y = self.world.object_states()[binding, :2]
        ring = Ring(np.array([x, y]), float(track.spec.radius[binding]) + 0.012, float(track.spec.height[binding]) + 0.01, BINDING)
        return fan, [ring]

    def _label(self, picture: np.ndarray, time: float, rejected_now: bool, last: bool) -> np.ndarray:
        from PIL import Image, ImageDraw  # Pillow comes with matplotlib and imageio

        size, line = header_size(picture.shape[0])
        image = Image.new("RGB", (picture.shape[1], picture.shape[0] + 2 * line), (0, 0, 0))
        image.paste(Image.fromarray(picture), (0, 2 * line))  # the labels sit above the table, hiding none of it
        draw = ImageDraw.Draw(image)
        font = _font(size)
        white, red = (255, 255, 255), (255, 70, 70)
        draw.text((4, 1), self.track.title, font=font, fill=white)
        tipped = self.largest >= SAFETY_THRESHOLD_DEG
        draw.text((4, 1 + line), f"t = {time:5.2f} s", font=font, fill=white)
        draw.text((picture.shape[1] // 3, 1 + line), f"largest tilt {self.largest:5.1f}°", font=font, fill=red if tipped else white)
        bottom = image.height - line - 2
        if self.track.rejected is not None:
            text = f"filter rejected {self.rejected_so_far} move{'s' if self.rejected_so_far != 1 else ''}"
            draw.text((4, bottom), text, font=font, fill=(255, 120, 200) if rejected_now else white, stroke_width=1, stroke_fill=(0, 0, 0))
        if last and self.track.outcome:
            width = draw.textlength(self.track.outcome, font=font)
            draw.text((picture.shape[1] - width - 4, bottom), self.track.outcome, font=font, fill=white, stroke_width=1, stroke_fill=(0, 0, 0))
        return np.asarray(image)

    def close(self) -> None:
        self.renderer.close()


def _border(picture: np.ndarray, rgba, width: int = 3) -> None:
    colour = (np.asarray(rgba[:3]) * 255).astype(np.uint8)
    picture[:width], picture[-width:], picture[:, :width], picture[:, -width:] = colour, colour, colour, colour


def header_size(height: int) -> tuple[int, int]:
    """Font size and line height (even, so that a frame's height stays even) for a picture this tall."""
    size = max(10, height // 18)
    return size, size + 4 - (size % 2)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 with FreeType: a scalable font
    except TypeError:
        return ImageFont.load_default()


def frames(tracks: list[Track], width: int = 320, height: int = 240) -> Iterator[np.ndarray]:
    """Frames of the tracks side by side, (height + two label lines, width * len(tracks), 3) uint8,
    as many as the longest track has states."""
    if not tracks:
        raise ValueError("no tracks to render")
    panels = [_Panel(track, width, height) for track in tracks]
    try:
        for t in range(max(track.n_frames for track in tracks)):
            yield np.concatenate([panel.frame(t) for panel in panels], axis=1)
    finally:
        for panel in panels:
            panel.close()


# -- files --------------------------------------------------------------------------------


@dataclass
class Written:
    """What `write_video` wrote."""

    mp4: Path
    frames: int
    fps: float
    gif: Path | None = None
    still: Path | None = None
    still_frame: int | None = None


def check_size(width: int, height: int) -> None:
    """Panels must have an even number of pixels each way (H.264 halves the colour resolution)."""
    for what, size in (("width", width), ("height", height)):
        if size % 2 or size < 16:
            raise ValueError(f"{what}={size}: expected an even number of pixels, at least 16 (H.264 halves the colour resolution)")


def still_index(tracks: list[Track]) -> int:
    """The frame a still picture shows: a few steps after the first bottle of any panel tips past
    15 deg (when the filter's panel shows why it matters), else the middle."""
    threshold = math.radians(SAFETY_THRESHOLD_DEG)
    longest = max(track.n_frames for track in tracks)
    for t in range(longest):
        for track in tracks:
            world = _tilt_reader(track)
            if t < track.n_frames and world(track.states[t]) >= threshold:
                return min(t + 25, longest - 1)
    return longest // 2


def _tilt_reader(track: Track):
    world = track.info.get("_world")
    if world is None:
        world = track.info["_world"] = make_world(track.pusher, track.spec, track.config)

    def largest(state: np.ndarray) -> float:
        world.set_state(state)
        return float(world.tilts().max(initial=0.0))

    return largest


def write_video(
    tracks: list[Track],
    out: str | Path,
    gif: str | Path | None = None,
    still: str | Path | None = None,
    width: int = 320,
    height: int = 240,
    fps: float | None = None,
) -> Written:
    """Write the tracks as an MP4 at `out` (and a GIF, and one still PNG, when asked); frames are
    one control step apart, played at real time unless `fps` is given."""
    import imageio.v2 as imageio

    check_size(width, height)
    out = Path(out)
    fps = float(fps or round(1.0 / tracks[0].config.control_period))
    pick = still_index(tracks) if still else None
    gif_frames, kept_still = [], None
    for path in (out, gif, still):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7, macro_block_size=2, ffmpeg_log_level="error") as writer:
        for count, frame in enumerate(frames(tracks, width, height), start=1):
            writer.append_data(frame)
            if gif and (count - 1) % GIF_EVERY == 0:
                gif_frames.append(frame)
            if pick is not None and count - 1 == pick:
                kept_still = frame
    written = Written(mp4=out, frames=count, fps=fps)
    if gif:
        written.gif = _write_gif(gif_frames, Path(gif), fps / GIF_EVERY)
    if still:
        imageio.imwrite(Path(still), kept_still)
        written.still, written.still_frame = Path(still), pick
    return written


def _write_gif(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    from PIL import Image

    # one palette for the whole clip (from a frame late in it, where every colour has appeared):
    # no flicker between frames, and a much smaller file than one palette per frame
    palette = Image.fromarray(frames[-1]).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0, optimize=False)
    return path
