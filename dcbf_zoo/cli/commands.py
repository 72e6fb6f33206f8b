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
from dataclasses import replace
from pathlib import Path

from dcbf_zoo._version import describe as describe_versions
from dcbf_zoo._version import stack_versions
from dcbf_zoo.cli.options import add_fields, default_of, from_args, positive_number, whole_number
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
from dcbf_zoo.evaluation.demo import DEFAULT_BARRIER, DEMO_CONTROLLERS, format_table, plot_demo, run_demo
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
from dcbf_zoo.sim.families import FAMILIES
from dcbf_zoo.sim.heading import HEADING_LIMIT, NO_TURN, RANDOM, heading_setting, setting_range
from dcbf_zoo.sim.robots import ROBOTS
from dcbf_zoo.zoo.load import check_zoo, user_cards_dir, zoo_entries, zoo_search_path
from dcbf_zoo.zoo import export_onnx
from dcbf_zoo.zoo.publish import publish
from dcbf_zoo.zoo.record import CARD

Subparsers = argparse._SubParsersAction
COUNT = whole_number(1)
"""How many of something (objects, episodes, workers): at least one."""


def _quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _workers(parser: argparse.ArgumentParser, function) -> None:
    """--workers, and where they run: --executor local|ray, --address, --retries (one `Executor`)."""
    default = default_of(function, "workers")
    parser.add_argument("--workers", type=COUNT, default=default, help=f"worker processes; with Ray, jobs at once (default {default})")
    add_fields(
        parser, Executor, flags={"kind": "--executor"}, choices={"kind": EXECUTORS},
        parsers={"retries": whole_number(0), "connect_timeout": positive_number},
    )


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


# -- demo ------------------------------------------------------------------------------


def add_demo(commands: Subparsers) -> None:
    demo = commands.add_parser("demo", help="run the controllers on one seeded clutter task; print a table, draw a PNG")
    demo.add_argument("--objects", type=COUNT, default=40, help="number of bottles (default 40)")
    demo.add_argument("--seed", type=int, default=3, help="task seed (default 3)")
    demo.add_argument("--out", default="demo.png", help="where to write the picture (default demo.png)")
    demo.add_argument(
        "--controllers", nargs="+", default=list(DEMO_CONTROLLERS), choices=DEMO_CONTROLLERS,
        help="which controllers to run (dcbf: Do Nothing through the learned filter)",
    )
    demo.add_argument("--barrier", default=DEFAULT_BARRIER, help=f"published barrier for the dcbf filter (default {DEFAULT_BARRIER})")
    demo.add_argument("--video", default=None, help="also write an MP4 of Do Nothing beside Do Nothing behind the filter, e.g. demo.mp4")
    _fan_option(demo, "in the --video")
    demo.add_argument(
        "--robot", default="sphere", choices=tuple(ROBOTS),
        help="what pushes: sphere (the kinematic ball of the zoo's data) or panda (a Franka Panda's tool tip) (default sphere)",
    )
    demo.set_defaults(run=run_demo_command)


def run_demo_command(args: argparse.Namespace) -> int:
    config = SceneConfig(n_objects=args.objects)
    out = _picture_out(args.out)
    print(f"dcbf demo: {args.objects} bottles, seed {args.seed}, robot {args.robot}", flush=True)
    video = _video_out(args.video) if args.video else None
    rows = run_demo(config, args.seed, tuple(args.controllers), barrier=args.barrier, robot=args.robot)
    print(format_table(rows))
    print(f"picture: {plot_demo(rows, config, out)}")
    if video:
        written = video_module.write_video(video_module.task_tracks(config, args.seed, args.barrier, robot=args.robot, fan=args.fan), video)
        print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
    return 0


# -- render ----------------------------------------------------------------------------


def _video_out(path: str, option: str = "--video") -> Path:
    out = _picture_out(path, option)
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"{option} {path}: expected an .mp4 file name")
    return out


def add_render(commands: Subparsers) -> None:
    parser = commands.add_parser(
        "render", help="an MP4 (and GIF) of a seeded task, Do Nothing beside the filter, or of a stored dataset episode replayed"
    )
    parser.add_argument("--objects", type=COUNT, default=40, help="number of bottles of the task (default 40)")
    parser.add_argument("--seed", type=int, default=3, help="task seed (default 3, the demo's)")
    parser.add_argument("--barrier", default=DEFAULT_BARRIER, help=f"published barrier behind Do Nothing (default {DEFAULT_BARRIER})")
    parser.add_argument("--margin", type=float, default=None, help="the filter's margin (default: the card's)")
    parser.add_argument("--dataset", default=None, help="instead of a task: a dataset (folder or name, e.g. bottles-4) whose episode to replay")
    parser.add_argument("--version", default=None, help="the dataset version (default: newest)")
    parser.add_argument("--part", default="base", help="the dataset part holding the episode (default base)")
    parser.add_argument("--episode", type=whole_number(0), default=0, help="episode index within the part (default 0)")
    parser.add_argument("--out", default="render.mp4", help="the MP4 to write (default render.mp4)")
    parser.add_argument("--gif", default=None, help="also write a GIF (every other frame), e.g. for a README")
    parser.add_argument("--still", default=None, help="also write one frame as a PNG (shortly after the first bottle tips)")
    parser.add_argument("--width", type=whole_number(16), default=320, help="pixels per panel (default 320)")
    parser.add_argument("--height", type=whole_number(16), default=240, help="pixels per panel (default 240)")
    parser.add_argument("--fps", type=positive_number, default=None, help="frames per second (default: real time, one frame per control step)")
    parser.add_argument("--robot", default="sphere", choices=tuple(ROBOTS), help="what pushes in a task (default sphere)")
    _fan_option(parser, "(a dataset episode: replayed through --barrier, which is asked at each step)")
    parser.set_defaults(run=run_render)


def _fan_option(parser: argparse.ArgumentParser, where: str) -> None:
    parser.add_argument(
        "--fan", action="store_true",
        help=f"draw the filter's candidate fan, coloured by B (red below its margin, green above), and outline the object that bound its choice {where}",
    )


def run_render(args: argparse.Namespace) -> int:
    out = _video_out(args.out, "--out")
    gif = _picture_out(args.gif, "--gif") if args.gif else None
    still = _picture_out(args.still, "--still") if args.still else None
    video_module.check_size(args.width, args.height)  # before any episode runs
    if args.dataset and args.fan:
        story = explaining.story_of_dataset(published_barrier(args.barrier), args.dataset, args.episode, args.part, args.version, args.margin)
        tracks = [video_module.story_track(story)]
    elif args.dataset:
        tracks = [video_module.dataset_track(args.dataset, args.episode, part=args.part, version=args.version)]
    else:
        config = SceneConfig(n_objects=args.objects)
        tracks = video_module.task_tracks(config, args.seed, args.barrier, margin=args.margin, robot=args.robot, fan=args.fan)
    for track in tracks:
        print(f"{track.title}: {track.n_frames - 1} steps, {track.outcome}" + (f", {track.n_rejected} moves rejected" if track.rejected is not None else ""))
    written = video_module.write_video(tracks, out, gif=gif, still=still, width=args.width, height=args.height, fps=args.fps)
    print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
    for path in (written.gif, written.still):
        if path:
            print(f"wrote {path}")
    return 0


# -- explain ---------------------------------------------------------------------------

EXPLAIN_DIR = Path("runs") / "explain"
"""Where `dcbf explain` draws unless told."""


def add_explain(commands: Subparsers) -> None:
    parser = commands.add_parser(
        "explain",
        help="why the filter decided: frozen spells, fallbacks and tips of one episode, a plot of B against the margin (and a value map, a Rerun recording)",
        description="Runs a benchmark task behind the filter (default), or replays a stored dataset episode (--dataset) or your recorded "
        "states (--steps) through it, every step explained; prints what it found and draws B over time.",
    )
    parser.add_argument("--barrier", default=DEFAULT_BARRIER, help=f"published barrier name or folder (default {DEFAULT_BARRIER})")
    parser.add_argument("--margin", type=float, default=None, help="the filter's margin (default: the card's)")
    parser.add_argument("--objects", type=COUNT, default=40, help="a task: number of objects (default 40)")
    parser.add_argument("--seed", type=int, default=3, help="a task: its seed (default 3)")
    parser.add_argument("--family", choices=tuple(FAMILIES), default="bottles", help="a task: the scene family (default bottles)")
    parser.add_argument("--robot", default="sphere", choices=tuple(ROBOTS), help="a task: what pushes (default sphere)")
    parser.add_argument(
        "--heading", type=_heading, default=0.0,
        help=f"a task: degrees the whole task is turned by, or {RANDOM} (drawn from the seed), as in dcbf benchmark (default 0)",
    )
    parser.add_argument("--dataset", default=None, help="instead of a task: a dataset (folder or name) whose episode to replay")
    parser.add_argument("--version", default=None, help="with --dataset: the version (default: newest)")
    parser.add_argument("--part", default="base", help="with --dataset: the part holding the episode (default base)")
    parser.add_argument("--episode", type=whole_number(0), default=0, help="with --dataset or a steps table: the episode (default 0)")
    parser.add_argument(
        "--steps", default=None,
        help="instead of a task: your recorded states, a .npz or .csv (columns in dcbf_zoo.evaluation.recorded_steps) or a Parquet steps table",
    )
    add_fields(parser, explaining.ExplainConfig, parsers={"min_frozen_steps": COUNT, "steps_before_tip": whole_number(0), "most_listed": COUNT})
    parser.add_argument(
        "--out", default=None,
        help="the plot of B over time: a .png, .jpg, .svg or .pdf, any other name gets .png added (default: runs/explain/, named by the settings)",
    )
    parser.add_argument("--value-map", type=whole_number(0), default=None, metavar="STEP", help="also draw B_global around the robot at this step")
    parser.add_argument("--rerun", default=None, metavar="FILE.rrd", help='also write the episode as a Rerun recording (needs pip install "dcbf_zoo[viewer]")')
    parser.add_argument("--video", default=None, help="also write an MP4 with the candidate fan (a task or a dataset episode of ours)")
    parser.set_defaults(run=run_explain)


def _explain_name(args: argparse.Namespace) -> str:
    barrier = Path(args.barrier).name + ("" if args.margin is None else f"_margin{args.margin:g}")
    if args.dataset:
        return f"{barrier}_{Path(args.dataset).name}_{args.part}_episode{args.episode}"
    if args.steps:
        return f"{barrier}_{Path(args.steps).stem}_episode{args.episode}"
    family = "" if args.family == "bottles" else f"{args.family}-"
    heading = "" if args.heading == 0 else f"_heading-{_turned(args.heading).rstrip('°')}"
    return f"{barrier}_{args.objects}-{family}objects_seed{args.seed}_{args.robot}{heading}"


def _turned(heading: float | str) -> str:
    return heading if heading == RANDOM else f"{heading:g}°"


def _story(args: argparse.Namespace, barrier, steps: RecordedSteps | None) -> explaining.Story:
    if args.dataset:
        return explaining.story_of_dataset(barrier, args.dataset, args.episode, args.part, args.version, args.margin)
    if steps is not None:
        return explaining.story_of_recording(barrier, steps, f"{Path(args.steps).name} (filtered by {args.barrier})", args.margin)
    config = replace(scene_for(args.objects, family_name=args.family), heading=setting_range(args.heading))
    heading = "" if args.heading == 0 else f", heading {_turned(args.heading)}"
    title = f"{args.barrier} on {args.objects} {args.family}, seed {args.seed}, {args.robot}{heading}"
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
    name = _explain_name(args)
    out = picture_file(_picture_out(args.out)) if args.out else EXPLAIN_DIR / f"{name}.png"
    _writable(out, "--out", args.out or str(out))  # the value map goes beside it
    recording = _picture_out(args.rerun, "--rerun") if args.rerun else None
    if recording is not None and recording.suffix != ".rrd":
        raise ValueError(f"--rerun {args.rerun}: expected a file name ending in .rrd")
    if recording is not None:
        rerun_sdk()  # before the episode: say now that the SDK is missing
        _writable(recording, "--rerun", args.rerun)
    video = _video_out(args.video) if args.video else None
    config = from_args(explaining.ExplainConfig, args)
    steps = read_recorded(args.steps, episode=args.episode) if args.steps else None  # a refused file says so before the barrier loads
    barrier = published_barrier(args.barrier)
    story = _story(args, barrier, steps)
    summary = explaining.summarise(story, config)
    print(explaining.format_summary(summary))
    print(f"picture: {plot_story(summary, out)}")
    if args.value_map is not None:
        print(f"value map: {plot_step_map(story, barrier, args.value_map, out.with_name(f'{out.stem}_step{args.value_map}.png'))}")
    if recording is not None:
        size = write_recording(summary, recording)
        print(f"recording: {recording} ({size / 1e3:.0f} kB, {size / 1e3 / max(story.steps * story.period, 1e-9):.0f} kB per second of episode); open it with: rerun {recording}")
    if video is not None:
        written = video_module.write_video([video_module.story_track(story)], video)
        print(f"video: {written.mp4} ({written.frames} frames at {written.fps:g} frames/s)")
    return 0


# -- collect ---------------------------------------------------------------------------


def add_collect(commands: Subparsers) -> None:
    parser = commands.add_parser("collect", help="collect episodes into a dataset (its base, or a new delta)")
    parser.add_argument("--out", required=True, help="dataset folder, e.g. datasets/bottles-4")
    add_fields(
        parser, SceneConfig, only=("n_objects", "area", "heading", "friction_cone"), flags={"n_objects": "--objects"},
        parsers={"n_objects": COUNT, "heading": _degrees}, choices={"friction_cone": FRICTION_CONES},
    )
    parser.add_argument(
        "--family", choices=tuple(FAMILIES), nargs="+", default=["bottles"],
        help="the scene family: its object kinds (sizes, masses), layout and push height (dcbf_zoo.sim.families; default bottles, "
        "the paper's); several make one part each, in order, the k-th collected with seed + k",
    )
    add_fields(parser, CollectRequest, skip=("scene",), choices={"policy": CONTROLLERS}, parsers={"episodes": COUNT})
    _workers(parser, collect)
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run with the same settings")
    parser.add_argument(
        "--regenerate", default=None,
        help="the command(s) that grow the full dataset, for the card of a sample (default: this command at 1,200 episodes)",
    )
    _quiet(parser)
    parser.set_defaults(run=run_collect)


def run_collect(args: argparse.Namespace) -> int:
    families = list(dict.fromkeys(args.family))
    requests = [
        from_args(CollectRequest, args, scene=from_args(SceneConfig, args, **FAMILIES[name]).to_dict(), seed=args.seed + k)
        for k, name in enumerate(families)
    ]
    config, request = requests[0].config, requests[0]
    family = f"--family {' '.join(families)} " if families != ["bottles"] else ""
    turned = f"--heading {config.heading[0]:g} {config.heading[1]:g} " if config.heading != NO_TURN else ""
    cone = f"--friction-cone {config.friction_cone} " if config.friction_cone != "pyramidal" else ""
    made_with = (
        f"dcbf collect --out {args.out} {family}--objects {config.n_objects} --area {config.area[0]:g} {config.area[1]:g} {turned}{cone}"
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
    for name, request in zip(families, requests):
        entry = collect(args.out, request, workers=args.workers, resume=args.resume, progress=not args.quiet, command=made_with, info=info, executor=executor)
        if _already_written(args.out, entry):
            continue
        c = entry["counts"]
        of = f" of family {name}" if family else ""
        print(
            f"{args.out}: wrote part {entry['id']} ({entry['kind']}){of}: {c['episodes']} episodes, {c['steps']} steps, "
            f"{c['transitions']} transitions, {c['unsafe']} unsafe"
        )
    return 0


# -- dataset info / validate / export-hf ---------------------------------------------------


def add_dataset(commands: Subparsers) -> None:
    dataset = commands.add_parser("dataset", help="inspect, check and export datasets")
    sub = dataset.add_subparsers(dest="dataset_command", required=True)
    info = sub.add_parser("info", help="versions, counts and safe/unsafe balance")
    info.add_argument("path")
    info.set_defaults(run=lambda args: print(format_info(args.path)) or 0)
    validate = sub.add_parser("validate", help="check a dataset; one line per problem, non-zero exit if any")
    validate.add_argument("path", help="a dataset folder, or a name from the search path (as `info` takes it)")
    validate.set_defaults(run=run_validate)
    export = sub.add_parser("export-hf", help="write transitions as a Hugging Face dataset")
    export.add_argument("path")
    export.add_argument("--out", required=True)
    export.add_argument("--version", default=None, help="dataset version (default: newest)")
    add_fields(export, TransitionConfig, only=("history", "free_space_keep"))
    export.add_argument("--parquet", action="store_true", help="write transitions.parquet (with --steps: steps.parquet) instead")
    export.add_argument("--steps", action="store_true", help="write the steps table (one row per step, what `dcbf dataset import` reads) instead of transitions")
    export.set_defaults(run=run_export)
    imports = sub.add_parser(
        "import",
        help="make a dataset (or, with --append, deltas) from a steps table recorded outside dcbf_zoo",
        description="Columns: " + "; ".join(f"{k} ({what}, {need})" for k, (what, need) in STEPS_COLUMNS.items()) + ". See the README.",
    )
    imports.add_argument("src", help="the steps table: a .parquet file, a folder of them, or a Hugging Face datasets folder (save_to_disk)")
    imports.add_argument("--out", required=True, help="the dataset folder to write (new, or existing with --append)")
    imports.add_argument("--name", default=None, help="the new dataset's name (default: the folder's name)")
    imports.add_argument("--license", required=True, help="licence of the steps, e.g. cc-by-4.0")
    imports.add_argument("--source", required=True, help="where the steps came from: simulator or robot, lab, paper")
    imports.add_argument("--append", action="store_true", help="add the steps to an existing dataset as new parts (deltas)")
    imports.set_defaults(run=run_import)


def run_validate(args: argparse.Namespace) -> int:
    # the folder named, or else a dataset of that name as `info` and `open_dataset` find it
    by_name = not is_path(args.path) and not Path(args.path).is_dir()
    root = dataset_folder(args.path) if by_name else Path(args.path)
    label = f"{args.path} ({root})" if by_name else args.path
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
    if args.steps:
        written, rows = write_steps(open_dataset(args.path, args.version), args.out, parquet=args.parquet)
        print(f"{written}: {rows} steps ({'parquet' if args.parquet else 'datasets.load_from_disk'}); `dcbf dataset import {written} ...` reads it back")
        return 0
    dataset = export_hf(args.path, args.out, version=args.version, config=from_args(TransitionConfig, args), parquet=args.parquet)
    print(f"{args.out}: {len(dataset)} transitions ({'parquet' if args.parquet else 'datasets.load_from_disk'})")
    return 0


def run_import(args: argparse.Namespace) -> int:
    out = _folder_out(args.out)
    command = f"dcbf dataset import {args.src} --out {args.out} --license {args.license} --source {shlex.quote(args.source)}"
    command += (f" --name {args.name}" if args.name else "") + (" --append" if args.append else "")
    started = time.perf_counter()
    table = read_steps(args.src)
    print(f"{args.src}: {len(table.step)} steps in {len(table.starts)} episodes checked")
    _on_interrupt(args, f"{args.out} holds the parts committed before the interruption, each complete")
    entries = import_steps(
        args.src, out, license=args.license, source=args.source, name=args.name, append=args.append, command=command, table=table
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
    print(f"{args.out}: imported in {time.perf_counter() - started:.1f} s; check it with `dcbf dataset validate {args.out}`")
    return 0


# -- publish / zoo list ----------------------------------------------------------------


def add_publish(commands: Subparsers) -> None:
    parser = commands.add_parser("publish", help="publish a trained checkpoint into your zoo as NAME (safetensors + model card)")
    parser.add_argument("checkpoint", help="a Lightning checkpoint written by recipes/train.py")
    parser.add_argument("--name", required=True, help="barrier name, e.g. bottles4-initial")
    parser.add_argument(
        "--cards-dir", default=None,
        help=f"the zoo folder to write into (default: your own, {user_cards_dir()}, looked in before the shipped zoo)",
    )
    # not dest "command": that one names the subcommand (`dcbf publish`) in every message
    parser.add_argument("--command", dest="training_command", default=None, help="the exact training command, recorded in the card")
    parser.add_argument("--summary", default="", help="one paragraph on what the barrier is")
    parser.add_argument("--limitation", action="append", default=[], help="a known limitation (repeatable)")
    margin = default_of(publish, "margin")
    parser.add_argument("--margin", type=float, default=margin, help=f"the filter's acceptance margin written into the card (default {margin}: B >= 0)")
    parser.add_argument("--alias", action="append", default=[], help="a short name the zoo also resolves to it, e.g. recommended (repeatable)")
    parser.set_defaults(run=run_publish)


def run_publish(args: argparse.Namespace) -> int:
    if not Path(args.checkpoint).is_file():
        raise ValueError(f"checkpoint {args.checkpoint} is not a file; expected a .ckpt written by recipes/train.py")
    folder = publish(
        args.checkpoint, args.name, cards_dir=args.cards_dir, command=args.training_command, summary=args.summary,
        limitations=args.limitation, margin=args.margin, aliases=args.alias,
    )
    print(f"published {args.name}: {folder}/model.safetensors and {folder}/README.md")
    return 0


def add_zoo(commands: Subparsers) -> None:
    zoo = commands.add_parser("zoo", help="the published barriers")
    sub = zoo.add_subparsers(dest="zoo_command", required=True)
    listing = sub.add_parser("list", help="published barriers with their dataset and headline metrics; exit 1 if any does not load")
    listing.add_argument(
        "--cards-dir", default=None,
        help="list only this folder (default: the search path, first wins: $DCBF_ZOO_CARDS, your own zoo, the shipped zoo)",
    )
    listing.set_defaults(run=run_zoo_list)


def run_zoo_list(args: argparse.Namespace) -> int:
    records, problems = check_zoo(args.cards_dir)
    _print_zoo(records, zoo_entries(args.cards_dir), zoo_search_path(args.cards_dir))
    # entries that do not load are left out of the table; say why, so a broken card is not just missing
    for name, why in problems.items():
        print(f"dcbf zoo list: {name} not listed: {why}", file=sys.stderr)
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


def add_export(commands: Subparsers) -> None:
    export = commands.add_parser("export", help="a published barrier for other runtimes")
    sub = export.add_subparsers(dest="export_command", required=True)
    onnx = sub.add_parser(
        "onnx", help="write a barrier's graphs as ONNX (encode, score, and both fused), checked against torch before anything is written"
    )
    onnx.add_argument("name", help="a zoo name (or alias, e.g. recommended) or a published folder's path")
    onnx.add_argument("--out", required=True, help="folder for encode.onnx, score.onnx, barrier.onnx, RUNTIME.md (the step around them, for other runtimes) and export.json")
    onnx.add_argument("--cards-dir", default=None, help="look the name up only in this folder")
    onnx.add_argument("--dataset", default=None, help=f"recorded windows to check on (default: the first found of {', '.join(export_onnx.DATASETS_CHECKED)})")
    onnx.add_argument("--samples", type=COUNT, default=4096, help="recorded windows checked, each at 17 robot positions (default 4096)")
    onnx.add_argument("--tolerance", type=positive_number, default=export_onnx.TOLERANCE, help=f"largest |ΔB| accepted (default {export_onnx.TOLERANCE:g})")
    onnx.add_argument(
        "--record", action="store_true",
        help="once checked, list the files in the barrier's card (replacing an entry of the same --out): "
        "a card in your own zoo, in --cards-dir or given by path, not the shipped zoo",
    )
    onnx.set_defaults(run=run_export_onnx)


def run_export_onnx(args: argparse.Namespace) -> int:
    out = _folder_out(args.out)
    if args.record:  # refused before the graphs are built and checked, so a refusal writes nothing
        export_onnx.recordable_folder(args.name, args.cards_dir)
    report = export_onnx.export_onnx(args.name, out, args.cards_dir, args.dataset, args.samples, args.tolerance)
    print(f"{report.name}: ONNX graphs checked against torch (one thread)")
    print("| inputs | B values compared | largest abs(ΔB) |")
    print("|---|---|---|")
    for source, delta in report.max_abs_delta.items():
        print(f"| {source} | {report.samples[source]} | {delta:.2e} |")
    print(f"largest |ΔB| = {report.largest:.2e} (tolerance {args.tolerance:g})")
    for path in report.files:
        print(f"wrote {path}")
    if args.record:
        print(f"recorded the export in {export_onnx.record_export(args.name, report, args.cards_dir) / CARD}")
    return 0


# -- refine / relabel ------------------------------------------------------------------


def add_refine(commands: Subparsers) -> None:
    parser = commands.add_parser("refine", help="one refinement round: re-simulate near-boundary states, write a delta")
    parser.add_argument("--dataset", required=True, help="dataset folder")
    parser.add_argument("--version", default=None, help="version to refine (default: newest)")
    parser.add_argument("--barrier", required=True, help="published barrier name or folder, or a training .ckpt")
    add_fields(parser, RefineConfig, choices={"mode": MODES})
    _workers(parser, refine)
    _quiet(parser)
    parser.set_defaults(run=run_refine)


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
    parser = commands.add_parser("relabel", help="label every transition by a stand-still look-ahead; write the changes as a labels delta")
    parser.add_argument("--dataset", required=True, help="dataset folder (its newest version is relabelled)")
    add_fields(parser, HoldLabelConfig)
    _workers(parser, relabel)
    _quiet(parser)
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


# -- plot value-map --------------------------------------------------------------------


def add_plot(commands: Subparsers) -> None:
    plot = commands.add_parser("plot", help="pictures")
    sub = plot.add_subparsers(dest="plot_command", required=True)
    value_map = sub.add_parser("value-map", help="B_global over end-effector positions for one scene")
    value_map.add_argument("--barrier", action="append", required=True, help="barrier name or folder (repeat to compare)")
    value_map.add_argument("--objects", type=COUNT, default=40, help="number of bottles (default 40)")
    value_map.add_argument("--seed", type=int, default=0, help="task seed (default 0)")
    push = default_of(plot_value_maps, "push_steps")
    value_map.add_argument("--push-steps", type=whole_number(0), default=push, help=f"Do Nothing steps first, so bottles are in contact (default {push})")
    value_map.add_argument("--out", default=None, help="where to write the picture (default: runs/value-map/, named by the settings)")
    value_map.set_defaults(run=run_value_map)


def run_value_map(args: argparse.Namespace) -> int:
    out = _picture_out(args.out) if args.out else default_out(args.barrier, args.objects, args.seed, args.push_steps)
    out = plot_value_maps(args.barrier, n_objects=args.objects, seed=args.seed, out=out, push_steps=args.push_steps)
    print(f"picture: {out}")
    return 0


# -- calibrate / benchmark -------------------------------------------------------------


def add_calibrate(commands: Subparsers) -> None:
    parser = commands.add_parser("calibrate", help="choose a published barrier's filter margin on validation tasks (--write: into its card)")
    parser.add_argument("barrier", help="published barrier name or folder")
    add_fields(parser, CalibrationConfig, flags={"counts": "--objects"}, parsers={"counts": COUNT, "episodes": COUNT})
    parser.add_argument("--write", action="store_true", help="write the chosen margin and the sweep into the card (default: only print them)")
    parser.add_argument("--cards-dir", default=None, help="the zoo folder holding the barrier (default: the search path; --write into an installed wheel's zoo goes to your own)")
    _workers(parser, calibrate)
    _quiet(parser)
    parser.set_defaults(run=run_calibrate)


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


def add_benchmark(commands: Subparsers) -> None:
    parser = commands.add_parser("benchmark", help="the paper's evaluation: methods x object counts x seeded episodes")
    add_fields(
        parser, bench.BenchmarkConfig, flags={"counts": "--objects"}, defaults={"methods": None},
        parsers={"methods": _method, "counts": COUNT, "episodes": COUNT, "oracle_episodes": whole_number(0), "heading": _heading, "perception": _perception},
        choices={"family": tuple(FAMILIES), "robot": tuple(ROBOTS), "friction_cone": FRICTION_CONES},
    )
    _workers(parser, bench.run_benchmark)
    parser.add_argument(
        "--out", default=None,
        help="results.jsonl (resumable: rerun with the same --out), tables and plots go here "
        "(default: a new runs/benchmark/<UTC time>/; the shipped results are --out docs/benchmark)",
    )
    parser.add_argument(
        "--update-cards", action="store_true",
        help="write each barrier's cells into its card (sphere benchmarks only: the cards report the zoo's own robot)",
    )
    parser.add_argument(
        "--suite", choices=tuple(SUITES), default=None,
        help="run a suite of scene families and counts instead (--family and --objects are then the suite's); "
        "default methods: Do Nothing, the published paper-scene and mixed barriers, the oracle",
    )
    _quiet(parser)
    parser.set_defaults(run=run_benchmark)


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


COMMANDS = (add_demo, add_render, add_explain, add_collect, add_dataset, add_publish, add_refine, add_relabel, add_plot, add_calibrate, add_benchmark, add_zoo, add_export)
