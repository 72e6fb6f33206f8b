"""The `dcbf` subcommands: each a parser-building function and the function that runs it.

Options come from the config dataclasses the commands hand to the package (`options.add_fields`),
so their defaults and help are written once, beside the fields. Counts are checked while parsing
(`whole_number`), paths before any work starts; what goes wrong later is raised and `main` turns
it into one line. A command that leaves something worth keeping when interrupted says what
(`_on_interrupt`), and every file a command writes is printed.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from dcbf_zoo._version import describe as describe_versions
from dcbf_zoo._version import stack_versions
from dcbf_zoo.cli.options import add_fields, default_of, from_args, option, positive_number, whole_number
from dcbf_zoo.cli.vocabulary import (
    COUNT, RECOMMENDED, Barrier, Dataset, Episode, Fan, Margin, Progress, Robot, Task, Workers, Zoo, counted,
)
from dcbf_zoo.control.baselines import CONTROLLERS
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.data.export import export_hf
from dcbf_zoo.data.dataset import dataset_folder, open_dataset
from dcbf_zoo.data.format import STAGING_DIR, STEPS_COLUMNS
from dcbf_zoo.data.importing import HOLD_LABELS_NOTE, import_steps
from dcbf_zoo.data.steps import read_steps, write_steps
from dcbf_zoo.data.info import format_info
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.data.transitions import TransitionConfig
from dcbf_zoo.data.validate import orphans, validate_dataset
from dcbf_zoo.evaluation import benchmark as bench
from dcbf_zoo.evaluation import video as video_module
from dcbf_zoo.evaluation.calibrate import CalibrationConfig, calibrate, write_calibration
from dcbf_zoo.evaluation.closed_loop import make_perception, published_barrier, scene_for
from dcbf_zoo.evaluation.rerun_view import rerun_sdk, write_recording
from dcbf_zoo.evaluation.demo import DEMO_CONTROLLERS, format_table, plot_demo, run_demo
from dcbf_zoo.evaluation import explain as explaining
from dcbf_zoo.evaluation.explain_plot import picture_file, plot_step_map, plot_story
from dcbf_zoo.evaluation.recorded_steps import RecordedSteps, read_recorded
from dcbf_zoo.evaluation.suite import SUITES, run_suite, suite_methods, suite_table, write_suite
from dcbf_zoo.evaluation.targets import card_notes
from dcbf_zoo.evaluation.value_map import default_out, plot_value_maps
from dcbf_zoo.jobs import EXECUTORS, Executor
from dcbf_zoo.places import is_path
from dcbf_zoo.refinement.round import MODES, RefineConfig, refine
from dcbf_zoo.sim.config import FRICTION_CONES, SceneConfig
from dcbf_zoo.sim.families import FAMILIES, Library
from dcbf_zoo.sim.heading import HEADING_LIMIT, NO_TURN, RANDOM, heading_setting, setting_range
from dcbf_zoo.sim.robots import ROBOTS
from dcbf_zoo.zoo.load import check_zoo, user_cards_dir, zoo_entries, zoo_search_path
from dcbf_zoo.zoo import export_onnx
from dcbf_zoo.zoo.publish import publish
from dcbf_zoo.zoo.record import CARD

Subparsers = argparse._SubParsersAction


def _command(commands: Subparsers, name: str, run, *options: type, **parser_keywords) -> argparse.ArgumentParser:
    """A subcommand whose options are the fields of `options` (dataclasses), run by `run`."""
    parser = commands.add_parser(name, **parser_keywords)
    for cls in options:
        add_fields(parser, cls)
    parser.set_defaults(run=run)
    return parser


def _workers(parser: argparse.ArgumentParser, function) -> None:
    """--workers (`function`'s default), and where they run: --executor local|ray, --address,
    --retries (one `Executor`), and --quiet."""
    add_fields(parser, Workers, defaults={"workers": default_of(function, "workers")})
    add_fields(
        parser, Executor, flags={"kind": "--executor"}, choices={"kind": EXECUTORS},
        parsers={"retries": whole_number(0), "connect_timeout": positive_number},
    )
    add_fields(parser, Progress)


def _executor(args: argparse.Namespace) -> Executor:
    """The parsed executor, refused now (one line) if it cannot run here (Ray not installed, or
    no cluster answering at --address), and connected: before the command takes any lock."""
    executor = from_args(Executor, args)
    executor.check()
    executor.connect(args.workers)
    return executor


def _on_interrupt(args: argparse.Namespace, kept: str) -> None:
    """Say what Ctrl-C leaves behind from here on; `main` prints it in its one line."""
    args.kept = kept


def _folder_out(path: str, option: str = "--out") -> Path:
    """An output folder: new, or an existing folder; an existing file is refused before any work."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option} {path} is an existing file; expected a folder (new, or one to add to)")
    return folder


def _picture_out(path: str, option: str = "--out") -> Path:
    """A picture's path: not a folder, and not below a file (its folder could not be made)."""
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{option} {path} is a folder; expected a picture's file name, e.g. {out / 'picture.png'}")
    above = next(p for p in out.parents if p.exists())  # the folder that would hold the new ones
    if not above.is_dir():
        raise ValueError(f"{option} {path}: {above} is a file, not a folder; expected a path whose folders can be made")
    return out


def _already_written(dataset: str, entry: dict) -> bool:
    """Say so when the dataset writer found this very run committed before (nothing written)."""
    if entry.get("already_committed"):
        print(f"{dataset}: this run is already committed as part {entry['id']} (run {entry['producer'].get('run', 'recorded before run ids')}); nothing written")
    return bool(entry.get("already_committed"))


def _print_table(rows: list[dict]) -> None:
    keys = list(rows[0].keys())
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(str(row[k]) for k in keys) + " |")


# -- checks made while parsing ------------------------------------------------------


def _degrees(text: str) -> float:
    """One end of a heading range, degrees in [-HEADING_LIMIT, HEADING_LIMIT]; anything else is refused while parsing."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and -HEADING_LIMIT <= value <= HEADING_LIMIT):
        raise argparse.ArgumentTypeError(f"got {text!r}; expected degrees in [-{HEADING_LIMIT:g}, {HEADING_LIMIT:g}]")
    return value


def _heading(text: str) -> float | str:
    """A benchmark's heading setting, DEG or random; anything else is refused while parsing."""
    try:
        return heading_setting(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected degrees in [-{HEADING_LIMIT:g}, {HEADING_LIMIT:g}] or {RANDOM}") from None


def _perception(text: str) -> str:
    """A perception spec the perception model reads; anything else is refused while parsing."""
    try:
        make_perception(text)
    except (TypeError, ValueError) as error:  # PerceptionConfig's own errors name the bad key
        raise argparse.ArgumentTypeError(f"got {text!r}: {error}") from None
    return text


def _method(text: str) -> str:
    """A benchmark method as --methods names it; anything else is refused while parsing."""
    if text in (*bench.BASELINES, bench.INITIAL, bench.ORACLE) or (text.startswith("ours:") and text[5:]):
        return text
    known = ", ".join((*bench.BASELINES, bench.INITIAL, bench.ORACLE))
    raise argparse.ArgumentTypeError(f"got {text!r}; expected one of {known} or ours:<published barrier>")


# -- demo ------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class DemoOptions(Fan, Robot, Task, Barrier):
    out: str = "demo.png"
    """Where to write the picture."""
    controllers: tuple[str, ...] = option(DEMO_CONTROLLERS, choices=DEMO_CONTROLLERS)
    """Which controllers to run (dcbf: Do Nothing behind the learned filter)."""
    video: str | None = None
    """Also write an MP4 of Do Nothing beside Do Nothing behind the filter, e.g. demo.mp4."""


def add_demo(commands: Subparsers) -> None:
    help_text = "run the controllers on one seeded clutter task; print a table, draw a PNG"
    _command(commands, "demo", run_demo_command, DemoOptions, help=help_text)


def run_demo_command(args: argparse.Namespace) -> int:
    configs = [SceneConfig(n_objects=n) for n in args.objects]  # every count checked before any task runs
    out = _picture_out(args.out)
    video = _video_out(args.video) if args.video else None
    for n, config in zip(args.objects, configs):
        print(f"dcbf demo: {n} bottles, seed {args.seed}, robot {args.robot}", flush=True)
        rows = run_demo(config, args.seed, tuple(args.controllers), barrier=args.barrier, robot=args.robot)
        print(format_table(rows))
        print(f"picture: {plot_demo(rows, config, counted(out, n, args.objects))}")
        if video:
            tracks = video_module.task_tracks(config, args.seed, args.barrier, robot=args.robot, fan=args.fan)
            written = video_module.write_video(tracks, counted(video, n, args.objects))
            print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
    return 0


# -- render ----------------------------------------------------------------------------


def _video_out(path: str, option: str = "--video") -> Path:
    out = _picture_out(path, option)
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"{option} {path}: expected an .mp4 file name")
    return out


@dataclass(frozen=True, kw_only=True)
class RenderOptions(Fan, Robot, Episode, Task, Margin, Barrier):
    out: str = "render.mp4"
    """The MP4 to write."""
    gif: str | None = None
    """Also write a GIF (every other frame), e.g. for a README."""
    still: str | None = None
    """Also write one frame as a PNG (shortly after the first bottle tips)."""
    width: int = option(320, parse=whole_number(16))
    """Pixels per panel."""
    height: int = option(240, parse=whole_number(16))
    """Pixels per panel."""
    fps: float | None = option(None, parse=positive_number)
    """Frames per second (default: real time, one frame per control step)."""


def add_render(commands: Subparsers) -> None:
    help_text = "an MP4 (and GIF) of a seeded task, Do Nothing beside the filter, or of a stored dataset episode replayed"
    _command(commands, "render", run_render, RenderOptions, help=help_text)


def run_render(args: argparse.Namespace) -> int:
    configs = [SceneConfig(n_objects=n) for n in args.objects]  # every count checked before any task runs
    out = _video_out(args.out, "--out")
    gif = _picture_out(args.gif, "--gif") if args.gif else None
    still = _picture_out(args.still, "--still") if args.still else None
    video_module.check_size(args.width, args.height)  # before any episode runs
    if args.dataset:  # one episode: the counts are a task's
        configs, counts = [None], (0,)
    else:
        counts = args.objects
    for n, config in zip(counts, configs):
        tracks = _render_tracks(args, config)
        for track in tracks:
            print(f"{track.title}: {track.n_frames - 1} steps, {track.outcome}" + (f", {track.n_rejected} moves rejected" if track.rejected is not None else ""))
        files = [counted(path, n, counts) if path else None for path in (out, gif, still)]
        written = video_module.write_video(tracks, files[0], gif=files[1], still=files[2], width=args.width, height=args.height, fps=args.fps)
        print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
        for path in (written.gif, written.still):
            if path:
                print(f"wrote {path}")
    return 0


def _render_tracks(args: argparse.Namespace, config: SceneConfig | None) -> list:
    """The panels of one video: a dataset episode (replayed through the filter with --fan), or a task."""
    if args.dataset and args.fan:
        story = explaining.story_of_dataset(published_barrier(args.barrier), args.dataset, args.episode, args.part, args.version, args.margin)
        return [video_module.story_track(story)]
    if args.dataset:
        return [video_module.dataset_track(args.dataset, args.episode, part=args.part, version=args.version)]
    return video_module.task_tracks(config, args.seed, args.barrier, margin=args.margin, robot=args.robot, fan=args.fan)


# -- explain ---------------------------------------------------------------------------

EXPLAIN_DIR = Path("runs") / "explain"
"""Where `dcbf explain` draws unless told."""


@dataclass(frozen=True, kw_only=True)
class ExplainOptions(Robot, Episode, Task, Margin, Barrier):
    family: str = option("bottles", choices=tuple(FAMILIES))
    """A task: the scene family."""
    heading: float | str = option(0.0, parse=_heading)
    """A task: degrees the whole task is turned by, or random (drawn from the seed), as in dcbf benchmark."""
    steps: str | None = None
    """Instead of a task: your recorded states, a .npz or .csv (columns in dcbf_zoo.evaluation.recorded_steps) or a Parquet steps table."""
    out: str | None = None
    """The plot of B over time: a .png, .jpg, .svg or .pdf, any other name gets .png added (default: runs/explain/, named by the settings)."""
    value_map: int | None = option(None, parse=whole_number(0), metavar="STEP")
    """Also draw B_global around the robot at this step."""
    rerun: str | None = option(None, metavar="FILE.rrd")
    """Also write the episode as a Rerun recording (needs pip install "dcbf_zoo[viewer]")."""
    video: str | None = None
    """Also write an MP4 with the candidate fan (a task or a dataset episode of ours)."""


def add_explain(commands: Subparsers) -> None:
    parser = _command(
        commands, "explain", run_explain, ExplainOptions,
        help="why the filter decided: frozen spells, fallbacks and tips of one episode, a plot of B against the margin (and a value map, a Rerun recording)",
        description="Runs a benchmark task behind the filter (default), or replays a stored dataset episode (--dataset) or your recorded "
        "states (--steps) through it, every step explained; prints what it found and draws B over time.",
    )
    add_fields(parser, explaining.ExplainConfig, parsers={"min_frozen_steps": COUNT, "steps_before_tip": whole_number(0), "most_listed": COUNT})


def _explain_name(args: argparse.Namespace, n: int) -> str:
    barrier = Path(args.barrier).name + ("" if args.margin is None else f"_margin{args.margin:g}")
    if args.dataset:
        return f"{barrier}_{Path(args.dataset).name}_{args.part}_episode{args.episode}"
    if args.steps:
        return f"{barrier}_{Path(args.steps).stem}_episode{args.episode}"
    family = "" if args.family == "bottles" else f"{args.family}-"
    heading = "" if args.heading == 0 else f"_heading-{_turned(args.heading).rstrip('°')}"
    return f"{barrier}_{n}-{family}objects_seed{args.seed}_{args.robot}{heading}"


def _turned(heading: float | str) -> str:
    return heading if heading == RANDOM else f"{heading:g}°"


def _story(args: argparse.Namespace, barrier, steps: RecordedSteps | None, n: int) -> explaining.Story:
    if args.dataset:
        return explaining.story_of_dataset(barrier, args.dataset, args.episode, args.part, args.version, args.margin)
    if steps is not None:
        return explaining.story_of_recording(barrier, steps, f"{Path(args.steps).name} (filtered by {args.barrier})", args.margin)
    config = replace(scene_for(n, family_name=args.family), heading=setting_range(args.heading))
    heading = "" if args.heading == 0 else f", heading {_turned(args.heading)}"
    title = f"{args.barrier} on {n} {args.family}, seed {args.seed}, {args.robot}{heading}"
    return explaining.story_of_task(barrier, config, args.seed, robot=args.robot, margin=args.margin, title=title)


def _writable(out: Path, option: str, given: str) -> None:
    """Refuse, before any step runs, an output that could not be written: the folder that would
    hold it (or the nearest one that exists, when its folders are still to be made) must take a
    new file, which is tried with one and removed; an existing file must open for writing."""
    folder = next(p for p in (out, *out.parents) if p.exists()) if not out.exists() else out
    try:
        if folder == out:
            with open(out, "ab"):  # appends nothing: the file is left as it was
                pass
        else:
            handle, probe = tempfile.mkstemp(prefix=".dcbf-probe-", dir=folder)
            os.close(handle)
            os.unlink(probe)
    except OSError as error:
        raise ValueError(f"{option} {given}: cannot be written ({folder}: {error.strerror or error}); expected a path in a folder you can write to") from None


def run_explain(args: argparse.Namespace) -> int:
    if args.dataset and args.steps:
        raise ValueError("--dataset and --steps: expected one source of states (or neither, for a task)")
    if args.video and args.steps:
        raise ValueError("--video with --steps: recorded states carry no MuJoCo scene to draw; a video needs a task or a dataset episode")
    counts = (0,) if args.dataset or args.steps else tuple(args.objects)  # one episode, or a task per count
    outs = [_explain_out(args, n, counts) for n in counts]
    recording = _recording_out(args)
    video = _video_out(args.video) if args.video else None
    config = from_args(explaining.ExplainConfig, args)
    steps = read_recorded(args.steps, episode=args.episode) if args.steps else None  # a refused file says so before the barrier loads
    barrier = published_barrier(args.barrier)
    for n, out in zip(counts, outs):
        story = _story(args, barrier, steps, n)
        summary = explaining.summarise(story, config)
        print(explaining.format_summary(summary))
        print(f"picture: {plot_story(summary, out)}")
        if args.value_map is not None:
            print(f"value map: {plot_step_map(story, barrier, args.value_map, out.with_name(f'{out.stem}_step{args.value_map}.png'))}")
        if recording is not None:
            _write_recording(summary, story, counted(recording, n, counts))
        if video is not None:
            written = video_module.write_video([video_module.story_track(story)], counted(video, n, counts))
            print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
    return 0


def _explain_out(args: argparse.Namespace, n: int, counts: tuple[int, ...]) -> Path:
    """The plot of the run at `n` objects, refused now if it could not be written (the value map goes beside it)."""
    out = counted(picture_file(_picture_out(args.out)), n, counts) if args.out else EXPLAIN_DIR / f"{_explain_name(args, n)}.png"
    _writable(out, "--out", args.out or str(out))
    return out


def _recording_out(args: argparse.Namespace) -> Path | None:
    """--rerun's file, refused now if it is not an .rrd, cannot be written, or the SDK is missing."""
    if not args.rerun:
        return None
    recording = _picture_out(args.rerun, "--rerun")
    if recording.suffix != ".rrd":
        raise ValueError(f"--rerun {args.rerun}: expected a file name ending in .rrd")
    rerun_sdk()  # before the episode: say now that the SDK is missing
    _writable(recording, "--rerun", args.rerun)
    return recording


def _write_recording(summary, story: explaining.Story, recording: Path) -> None:
    size = write_recording(summary, recording)
    per_second = size / 1e3 / max(story.steps * story.period, 1e-9)
    print(f"recording: {recording} ({size / 1e3:.0f} kB, {per_second:.0f} kB per second of episode); open it with: rerun {recording}")


# -- collect ---------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class CollectOptions:
    out: str
    """The dataset folder to write (new, or one to add parts to), e.g. datasets/bottles-4."""
    objects: tuple[int, ...] = option((SceneConfig.n_objects,), parse=COUNT)
    """Objects per scene; several make one part each, in order (for each --family)."""
    family: tuple[str, ...] = option(("bottles",), choices=tuple(FAMILIES))
    """The scene family: its object kinds (sizes, masses), layout and push height (dcbf_zoo.sim.families;
    bottles is the paper's); several make one part each, in order, the k-th part collected with seed + k."""
    resume: bool = False
    """Continue an interrupted run with the same settings."""
    regenerate: str | None = None
    """The command(s) that grow the full dataset, for the card of a sample (default: this command at 1,200 episodes)."""


def add_collect(commands: Subparsers) -> None:
    parser = _command(commands, "collect", run_collect, CollectOptions, help="collect episodes into a dataset (its base, or a new delta)")
    add_fields(
        parser, SceneConfig, only=("area", "heading", "friction_cone", *LIBRARY_FIELDS),
        parsers={"heading": _degrees}, choices={"friction_cone": FRICTION_CONES},
    )
    add_fields(parser, CollectRequest, skip=("scene",), choices={"policy": CONTROLLERS}, parsers={"episodes": COUNT})
    _workers(parser, collect)


LIBRARY_FIELDS = ("objects_from", "object_names", "object_up")
"""The scene options that say which object models a family draws (`SceneConfig.objects_from`)."""


def _family_fields(name: str, args: argparse.Namespace) -> dict:
    """Family `name`'s fields, with the library the command names (--objects-from and its
    companions) in place of the family's own; --objects-from with the default family takes the
    household family's push height and layout for the named models."""
    library = Library(*(tuple(getattr(args, k)) for k in LIBRARY_FIELDS))
    return {**FAMILIES[library.base(name)], **library.fields()}


def _library_flags(config: SceneConfig, args: argparse.Namespace) -> str:
    """The library options of the command line that made `config`, as given."""
    return "".join(f"--{k.replace('_', '-')} {' '.join(getattr(args, k))} " for k in LIBRARY_FIELDS if getattr(args, k))


def run_collect(args: argparse.Namespace) -> int:
    families, counts = list(dict.fromkeys(args.family)), list(dict.fromkeys(args.objects))
    parts = [(name, n) for name in families for n in counts]  # the k-th part is collected with seed + k
    requests = [
        from_args(CollectRequest, args, scene=from_args(SceneConfig, args, n_objects=n, **_family_fields(name, args)).to_dict(), seed=args.seed + k)
        for k, (name, n) in enumerate(parts)
    ]
    config, request = requests[0].config, requests[0]
    family = f"--family {' '.join(families)} " if families != ["bottles"] else ""
    turned = f"--heading {config.heading[0]:g} {config.heading[1]:g} " if config.heading != NO_TURN else ""
    cone = f"--friction-cone {config.friction_cone} " if config.friction_cone != "pyramidal" else ""
    made_with = (
        f"dcbf collect --out {args.out} {family}{_library_flags(config, args)}--objects {' '.join(map(str, counts))} "
        f"--area {config.area[0]:g} {config.area[1]:g} {turned}{cone}"
        f"--episodes {request.episodes} --policy {request.policy} --workers {args.workers} --seed {request.seed}"
    )
    paper_scale = made_with.replace(f"--out {args.out} ", f"--out {args.out.rstrip('/')}-paper ").replace(
        f"--episodes {request.episodes} ", "--episodes 1200 "
    )
    info = {"regenerate": args.regenerate or (paper_scale if request.episodes < 1200 else made_with)}
    if args.regenerate:
        info["regenerate_label"] = "This is a sample; the full dataset comes from:"
    staged = _folder_out(args.out) / STAGING_DIR
    _on_interrupt(args, f"finished episodes stay staged in {staged}: rerun with --resume to finish")
    executor = _executor(args)
    for (name, n), request in zip(parts, requests):
        entry = collect(args.out, request, workers=args.workers, resume=args.resume, progress=not args.quiet, command=made_with, info=info, executor=executor)
        if _already_written(args.out, entry):
            continue
        c = entry["counts"]
        of = (f" of family {name}" if family else "") + (f" at {n} objects" if len(counts) > 1 else "")
        print(
            f"{args.out}: wrote part {entry['id']} ({entry['kind']}){of}: {c['episodes']} episodes, {c['steps']} steps, "
            f"{c['transitions']} transitions, {c['unsafe']} unsafe"
        )
    return 0


# -- dataset info / validate / export-hf ---------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ExportHfOptions(Dataset):
    out: str
    """The folder to write."""
    table: str = option("transitions", choices=("transitions", "steps"))
    """What to write: transitions, or the steps table (one row per step, what `dcbf dataset import` reads)."""
    parquet: bool = False
    """Write transitions.parquet (with --table steps: steps.parquet) instead of a Hugging Face datasets folder."""


@dataclass(frozen=True, kw_only=True)
class ImportOptions:
    steps: str
    """The steps table: a .parquet file, a folder of them, or a Hugging Face datasets folder (save_to_disk)."""
    out: str
    """The dataset folder to write (new, or existing with --append)."""
    name: str | None = None
    """The new dataset's name (default: the folder's name)."""
    license: str
    """Licence of the steps, e.g. cc-by-4.0."""
    source: str
    """Where the steps came from: simulator or robot, lab, paper."""
    append: bool = False
    """Add the steps to an existing dataset as new parts (deltas)."""


def add_dataset(commands: Subparsers) -> None:
    dataset = commands.add_parser("dataset", help="inspect, check, export and import datasets")
    sub = dataset.add_subparsers(dest="dataset_command", required=True)
    info = sub.add_parser("info", help="versions, counts and safe/unsafe balance")
    add_fields(info, Dataset, skip=("version",))
    info.set_defaults(run=lambda args: print(format_info(args.dataset)) or 0)
    validate = sub.add_parser("validate", help="check a dataset; one line per problem, non-zero exit if any")
    add_fields(validate, Dataset, skip=("version",))
    validate.set_defaults(run=run_validate)
    export = _command(sub, "export-hf", run_export, ExportHfOptions, help="write transitions (or the steps table) as a Hugging Face dataset")
    add_fields(export, TransitionConfig, only=("history", "free_space_keep"))
    columns = "; ".join(f"{k} ({what}, {need})" for k, (what, need) in STEPS_COLUMNS.items())
    _command(
        sub, "import", run_import, ImportOptions, description=f"Columns: {columns}. See the README.",
        help="make a dataset (or, with --append, deltas) from a steps table recorded outside dcbf_zoo",
    )


def run_validate(args: argparse.Namespace) -> int:
    # the folder named, or else a dataset of that name as `info` and `open_dataset` find it
    by_name = not is_path(args.dataset) and not Path(args.dataset).is_dir()
    root = dataset_folder(args.dataset) if by_name else Path(args.dataset)
    label = f"{args.dataset} ({root})" if by_name else args.dataset
    problems = validate_dataset(root)
    for line in problems:
        print(f"{label}: {line}")
    if problems:
        print(f"dcbf dataset validate: {label}: {len(problems)} problem(s) found", file=sys.stderr)
        return 1
    for orphan in orphans(root):
        print(f"{label}: note: {orphan} is not in the manifest (left by an interrupted writer; ignored)")
    print(f"{label}: valid")
    return 0


def run_export(args: argparse.Namespace) -> int:
    _folder_out(args.out)
    if args.table == "steps":
        written, rows = write_steps(open_dataset(args.dataset, args.version), args.out, parquet=args.parquet)
        print(f"{written}: {rows} steps ({'parquet' if args.parquet else 'datasets.load_from_disk'}); `dcbf dataset import --steps {written} ...` reads it back")
        return 0
    dataset = export_hf(args.dataset, args.out, version=args.version, config=from_args(TransitionConfig, args), parquet=args.parquet)
    print(f"{args.out}: {len(dataset)} transitions ({'parquet' if args.parquet else 'datasets.load_from_disk'})")
    return 0


def run_import(args: argparse.Namespace) -> int:
    out = _folder_out(args.out)
    command = f"dcbf dataset import --steps {args.steps} --out {args.out} --license {args.license} --source {shlex.quote(args.source)}"
    command += (f" --name {args.name}" if args.name else "") + (" --append" if args.append else "")
    started = time.perf_counter()
    table = read_steps(args.steps)
    print(f"{args.steps}: {len(table.step)} steps in {len(table.starts)} episodes checked")
    _on_interrupt(args, f"{args.out} holds the parts committed before the interruption, each complete")
    entries = import_steps(
        args.steps, out, license=args.license, source=args.source, name=args.name, append=args.append, command=command, table=table
    )
    for entry in entries:
        if _already_written(args.out, entry):
            continue
        c = entry["counts"]
        print(
            f"{args.out}: wrote part {entry['id']} ({entry['kind']}): {c['episodes']} episodes, {c['steps']} steps, "
            f"{entry['n_objects']} objects each, {c['transitions']} transitions, {c['unsafe']} unsafe by tilt, "
            f"{c['overrides']} labels from the table's own column"
        )
    print(f"{args.out}: {HOLD_LABELS_NOTE}")
    print(f"{args.out}: imported in {time.perf_counter() - started:.1f} s; check it with `dcbf dataset validate --dataset {args.out}`")
    return 0


# -- publish / zoo -------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PublishOptions(Zoo):
    checkpoint: str
    """A Lightning checkpoint written by recipes/train.py."""
    barrier: str
    """The name to publish the barrier under, e.g. bottles4-mine: the name every other command's --barrier then takes."""
    # not dest "command": that one names the subcommand (`dcbf publish`) in every message
    training_command: str | None = option(None, flag="--command")
    """The exact training command, recorded in the card."""
    summary: str = ""
    """One paragraph on what the barrier is."""
    limitation: tuple[str, ...] = ()
    """Known limitations (repeatable)."""
    margin: float = default_of(publish, "margin")
    """The filter's acceptance margin written into the card (B >= margin accepts a move)."""
    alias: tuple[str, ...] = ()
    """Short names the zoo also resolves to it, e.g. recommended (repeatable)."""


def add_publish(commands: Subparsers) -> None:
    help_text = "publish a trained checkpoint into your zoo as --barrier NAME (safetensors + model card)"
    _command(commands, "publish", run_publish, PublishOptions, help=help_text)


def run_publish(args: argparse.Namespace) -> int:
    if not Path(args.checkpoint).is_file():
        raise ValueError(f"--checkpoint {args.checkpoint} is not a file; expected a .ckpt written by recipes/train.py")
    folder = publish(
        args.checkpoint, args.barrier, cards_dir=args.cards_dir, command=args.training_command, summary=args.summary,
        limitations=list(args.limitation), margin=args.margin, aliases=list(args.alias),
    )
    print(f"published {args.barrier}: {folder}/model.safetensors and {folder}/README.md")
    return 0


def add_zoo(commands: Subparsers) -> None:
    help_text = "the published barriers with their dataset and headline metrics; exit 1 if any does not load"
    _command(commands, "zoo", run_zoo_list, Zoo, help=help_text)


def run_zoo_list(args: argparse.Namespace) -> int:
    records, problems = check_zoo(args.cards_dir)
    _print_zoo(records, zoo_entries(args.cards_dir), zoo_search_path(args.cards_dir))
    # entries that do not load are left out of the table; say why, so a broken card is not just missing
    for name, why in problems.items():
        print(f"dcbf zoo: {name} not listed: {why}", file=sys.stderr)
    return 1 if problems else 0


def _print_zoo(records: list, folders: dict, search: list[Path]) -> None:
    if not records:
        print(f"no published barriers in {', '.join(map(str, search))}")
        return
    print("| name | dataset | parameters | sigma | margin | control period | val acc safe | val acc unsafe | zoo |")
    print("|---|---|---|---|---|---|---|---|---|")
    for record in records:
        e = record.registry_entry()
        period = f"{e['control_period'] * 1e3:g} ms" if e["control_period"] else "not recorded"
        zoo = search.index(folders[e["name"]].parent) + 1
        name = e["name"] + "".join(f" (**{alias}**)" for alias in record.aliases)
        print(
            f"| {name} | {e['dataset']} | {e['parameters']} | {e['sigma']} | {e['margin']:g} | {period} | "
            f"{e.get('acc_safe', float('nan')):.3f} | {e.get('acc_unsafe', float('nan')):.3f} | {zoo} |"
        )
    print("zoo: " + "; ".join(f"{i} = {folder}" for i, folder in enumerate(search, 1)) + " (a name is taken from the first that holds it)")


# -- export ----------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ExportOnnxOptions(Zoo, Barrier):
    out: str
    """Folder for encode.onnx, score.onnx, barrier.onnx, RUNTIME.md (the step around them, for other runtimes) and export.json."""
    dataset: str | None = None
    """Recorded windows to check on (default: the first of dcbf_zoo.zoo.export_onnx.DATASETS_CHECKED that the dataset search path holds)."""
    samples: int = option(4096, parse=COUNT)
    """Recorded windows checked, each at 17 robot positions."""
    tolerance: float = option(export_onnx.TOLERANCE, parse=positive_number)
    """Largest |ΔB| accepted."""
    record: bool = False
    """Once checked, list the files in the barrier's card (replacing an entry of the same --out): a card in
    your own zoo, in --cards-dir or given by path, not the shipped zoo."""


def add_export(commands: Subparsers) -> None:
    help_text = "write a barrier's graphs as ONNX (encode, score, and both fused), checked against torch before anything is written"
    _command(commands, "export-onnx", run_export_onnx, ExportOnnxOptions, help=help_text)


def run_export_onnx(args: argparse.Namespace) -> int:
    out = _folder_out(args.out)
    if args.record:  # refused before the graphs are built and checked, so a refusal writes nothing
        export_onnx.recordable_folder(args.barrier, args.cards_dir)
    report = export_onnx.export_onnx(args.barrier, out, args.cards_dir, args.dataset, args.samples, args.tolerance)
    print(f"{report.name}: ONNX graphs checked against torch (one thread)")
    print("| inputs | B values compared | largest abs(ΔB) |")
    print("|---|---|---|")
    for source, delta in report.max_abs_delta.items():
        print(f"| {source} | {report.samples[source]} | {delta:.2e} |")
    print(f"largest |ΔB| = {report.largest:.2e} (tolerance {args.tolerance:g})")
    for path in report.files:
        print(f"wrote {path}")
    if args.record:
        print(f"recorded the export in {export_onnx.record_export(args.barrier, report, args.cards_dir) / CARD}")
    return 0


# -- refine / relabel ------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class RefineOptions(Dataset):
    barrier: str = RECOMMENDED
    """The barrier whose boundary is re-simulated: as --barrier anywhere (a name, an alias, a published folder), or a training .ckpt."""


def add_refine(commands: Subparsers) -> None:
    help_text = "one refinement round: re-simulate near-boundary states, write a delta"
    parser = _command(commands, "refine", run_refine, RefineOptions, help=help_text)
    add_fields(parser, RefineConfig, choices={"mode": MODES})
    _workers(parser, refine)


def run_refine(args: argparse.Namespace) -> int:
    staged = Path(args.dataset) / STAGING_DIR
    _on_interrupt(args, f"finished re-simulations stay staged in {staged}: rerun the same command to finish the round")
    config, executor = from_args(RefineConfig, args), _executor(args)
    entry = refine(args.dataset, args.barrier, config, version=args.version, workers=args.workers, progress=not args.quiet, executor=executor)
    if _already_written(args.dataset, entry):
        if args.version is None:  # "newest" meant the version this round refined, not its own delta
            print(f"{args.dataset}: that round refined {entry['producer']['source_version']}; to refine {entry['id']} as well, add --version {entry['id']}")
        return 0
    c = entry["counts"]
    print(
        f"{args.dataset}: wrote delta {entry['id']}: {entry['producer']['selected']} states re-simulated, {c['steps']} steps, "
        f"{c['transitions']} transitions, {c['unsafe']} unsafe"
    )
    return 0


def add_relabel(commands: Subparsers) -> None:
    help_text = "label every transition by a stand-still look-ahead; write the changes to the newest version as a labels delta"
    parser = commands.add_parser("relabel", help=help_text)
    add_fields(parser, Dataset, skip=("version",))
    add_fields(parser, HoldLabelConfig)
    _workers(parser, relabel)
    parser.set_defaults(run=run_relabel)


def run_relabel(args: argparse.Namespace) -> int:
    config = from_args(HoldLabelConfig, args)
    command = f"dcbf relabel --dataset {args.dataset} --hold {config.hold} --workers {args.workers}"
    _on_interrupt(args, f"nothing written: {args.dataset} is as it was")
    entry = relabel(args.dataset, config, workers=args.workers, progress=not args.quiet, command=command, executor=_executor(args))
    if entry is None:
        print(f"{args.dataset}: every label already agrees with the {config.hold}-step hold rule; nothing written")
        return 0
    if _already_written(args.dataset, entry):
        return 0
    p = entry["producer"]
    print(
        f"{args.dataset}: wrote labels delta {entry['id']}: {p['to_unsafe']} samples now unsafe, {p['to_safe']} now safe; "
        f"{p['hold_unsafe']} of {p['labelled']} transitions unsafe by the hold rule"
    )
    return 0


# -- value-map --------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ValueMapOptions(Task):
    barrier: tuple[str, ...] = (RECOMMENDED,)
    """Published barriers, one panel each (as --barrier anywhere)."""
    push_steps: int = option(default_of(plot_value_maps, "push_steps"), parse=whole_number(0))
    """Do Nothing steps first, so bottles are in contact."""
    out: str | None = None
    """Where to write the picture (default: runs/value-map/, named by the settings)."""


def add_value_map(commands: Subparsers) -> None:
    help_text = "a picture of B_global over end-effector positions for one scene"
    _command(commands, "value-map", run_value_map, ValueMapOptions, help=help_text)


def run_value_map(args: argparse.Namespace) -> int:
    barriers = list(args.barrier)
    for n in args.objects:
        out = counted(_picture_out(args.out), n, args.objects) if args.out else default_out(barriers, n, args.seed, args.push_steps)
        out = plot_value_maps(barriers, n_objects=n, seed=args.seed, out=out, push_steps=args.push_steps)
        print(f"picture: {out}")
    return 0


# -- calibrate / benchmark -------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class CalibrateOptions(Zoo, Barrier):
    write: bool = False
    """Write the chosen margin and the sweep into the card (default: only print them; into an installed wheel's zoo goes to your own)."""


def add_calibrate(commands: Subparsers) -> None:
    help_text = "choose a published barrier's filter margin on validation tasks (--write: into its card)"
    parser = _command(commands, "calibrate", run_calibrate, CalibrateOptions, help=help_text)
    add_fields(parser, CalibrationConfig, flags={"counts": "--objects"}, parsers={"counts": COUNT, "episodes": COUNT})
    _workers(parser, calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    config = from_args(CalibrationConfig, args)
    _on_interrupt(args, "nothing written")
    result = calibrate(args.barrier, config, cards_dir=args.cards_dir, workers=args.workers, progress=not args.quiet, executor=_executor(args))
    _print_table(result.rows)
    if not args.write:
        print(f"{args.barrier}: best filter margin {result.margin}; card unchanged (--write records it)")
        return 0
    folder = write_calibration(args.barrier, result, cards_dir=args.cards_dir)
    print(f"{args.barrier}: filter margin {result.margin} and its sweep written into {folder}")
    return 0


@dataclass(frozen=True, kw_only=True)
class BenchmarkOptions:
    out: str | None = None
    """results.jsonl (resumable: rerun with the same --out), tables and plots go here (default: a new
    runs/benchmark/<UTC time>/; the shipped results are --out docs/rates/paper)."""
    update_cards: bool = False
    """Write each barrier's cells into its card (sphere benchmarks only: the cards report the zoo's own robot)."""
    suite: str | None = option(None, choices=tuple(SUITES))
    """Run a suite of scene families and counts instead (--family and --objects are then the suite's);
    default methods: Do Nothing, the published paper-scene and mixed barriers, the oracle."""


def add_benchmark(commands: Subparsers) -> None:
    help_text = "the paper's evaluation: methods x object counts x seeded episodes"
    parser = commands.add_parser("benchmark", help=help_text)
    add_fields(
        parser, bench.BenchmarkConfig, flags={"counts": "--objects"}, defaults={"methods": None},
        parsers={"methods": _method, "counts": COUNT, "episodes": COUNT, "oracle_episodes": whole_number(0), "heading": _heading, "perception": _perception},
        choices={"family": tuple(FAMILIES), "robot": tuple(ROBOTS), "friction_cone": FRICTION_CONES},
    )
    _workers(parser, bench.run_benchmark)
    add_fields(parser, BenchmarkOptions)
    parser.set_defaults(run=run_benchmark)


def run_benchmark(args: argparse.Namespace) -> int:
    if args.suite:
        return run_suite_command(args)
    methods = tuple(args.methods or bench.default_methods(args.initial))
    config = from_args(bench.BenchmarkConfig, args, methods=methods)
    if args.update_cards and config.robot != "sphere":
        raise ValueError(f"--update-cards with --robot {config.robot}: the cards report the sphere benchmark; drop one of them")
    if args.update_cards and bench.settings_line(config):
        raise ValueError(
            "--update-cards with --heading, --perception or --friction-cone: the cards report the benchmark along +x, "
            "on exact states and the pyramidal cone; drop one of them"
        )
    _check_barriers(config)
    executor = _executor(args)
    out = _folder_out(args.out) if args.out else bench.fresh_run_folder()
    print(f"dcbf benchmark: results go to {out}", flush=True)
    _version_notes(config)
    _on_interrupt(args, f"finished episodes stay in {out / 'results.jsonl'}: rerun with --out {out} to finish")
    started = time.perf_counter()
    rows = bench.run_benchmark(config, out, workers=args.workers, progress=not args.quiet, executor=executor)
    wall = time.perf_counter() - started
    cells = bench.summarise(rows, methods, config.counts)
    print(bench.markdown_table(cells))
    for m in methods:
        latency = [c["latency_ms"] for c in cells if c["method"] == m]
        if latency:
            print(f"mean step latency {m}: {', '.join(f'{v:.2f}' for v in latency)} ms at {list(config.counts)} bottles")
    print(f"wall time of this run: {wall / 60:.1f} min ({len(rows)} episodes in {out / 'results.jsonl'})")
    print(f"wrote {', '.join(str(p) for p in bench.write_results(cells, rows, config, out))}")
    if args.update_cards:
        _update_cards(cells, config)
    return 0


def run_suite_command(args: argparse.Namespace) -> int:
    methods = tuple(args.methods or suite_methods())
    config = from_args(bench.BenchmarkConfig, args, methods=methods)
    _check_barriers(config)
    executor = _executor(args)
    out = _folder_out(args.out) if args.out else bench.fresh_run_folder()
    _version_notes(config)
    _on_interrupt(args, f"finished episodes stay in {out}/*/results.jsonl: rerun with --out {out} to finish")
    started = time.perf_counter()
    cells = run_suite(args.suite, config, out, workers=args.workers, progress=not args.quiet, executor=executor)
    print(suite_table(cells))
    print(f"wall time of this run: {(time.perf_counter() - started) / 60:.1f} min")
    print(f"wrote {', '.join(str(p) for p in write_suite(cells, out, config))}")
    return 0


def _barriers_of(config) -> list[str]:
    """The published barriers a benchmark's methods name (`initial`, `ours:<name>`), in order."""
    names = [config.initial if m == bench.INITIAL else m.split(":", 1)[1] if m.startswith("ours:") else None for m in config.methods]
    return list(dict.fromkeys(n for n in names if n))


def _check_barriers(config) -> None:
    """Load every barrier the methods name before any episode runs (or any folder is made): a
    name that is not in the zoo is refused in one line that lists the zoo's barriers, rather than
    after the episodes, when `--update-cards` would find no cells to write."""
    for name in _barriers_of(config):
        published_barrier(name)  # BarrierLoadError: what is wrong, and the zoo's names (loaded once: the episodes reuse it)


def _version_notes(config) -> None:
    """Say when the results this run is compared with were made with another MuJoCo, torch or NumPy."""
    notes = bench.version_notes(config)
    for note in notes:
        print(f"dcbf benchmark: note: {note}", flush=True)
    if notes:
        print(f"dcbf benchmark: running {describe_versions(stack_versions())}; `make setup` installs the pinned ones (README: Versions)", flush=True)


def _update_cards(cells: list[dict], config) -> None:
    for m in config.methods:
        name = config.initial if m == bench.INITIAL else m.split(":", 1)[1] if m.startswith("ours:") else None
        if name:
            mine = [c for c in cells if c["method"] == m]
            print(f"updated {bench.attach_to_card(name, mine, card_notes(m, cells))}")


COMMANDS = (add_demo, add_render, add_explain, add_collect, add_dataset, add_publish, add_refine, add_relabel, add_value_map, add_calibrate, add_benchmark, add_zoo, add_export)
