"""The `dcbf` subcommands: each a parser-building function and the function that runs it.

Options come from the config dataclasses the commands hand to the package (`options.add_fields`),
so their defaults and help are written once, beside the fields.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from dcbf_zoo.cli.options import add_fields, default_of, from_args
from dcbf_zoo.control.baselines import CONTROLLERS
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.data.export import export_hf
from dcbf_zoo.data.info import format_info
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.data.transitions import TransitionConfig
from dcbf_zoo.data.validate import orphans, validate_dataset
from dcbf_zoo.evaluation import benchmark as bench
from dcbf_zoo.evaluation.calibrate import CalibrationConfig, calibrate
from dcbf_zoo.evaluation.demo import DEFAULT_BARRIER, DEMO_CONTROLLERS, format_table, plot_demo, run_demo
from dcbf_zoo.evaluation.targets import card_notes
from dcbf_zoo.evaluation.value_map import plot_value_maps
from dcbf_zoo.refinement.round import MODES, RefineConfig, refine
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.zoo.load import list_barriers
from dcbf_zoo.zoo.publish import publish

Subparsers = argparse._SubParsersAction


def _quiet(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _workers(parser: argparse.ArgumentParser, function) -> None:
    default = default_of(function, "workers")
    parser.add_argument("--workers", type=int, default=default, help=f"worker processes (default {default})")


def _print_table(rows: list[dict]) -> None:
    keys = list(rows[0].keys())
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(str(row[k]) for k in keys) + " |")


# -- demo ------------------------------------------------------------------------------


def add_demo(commands: Subparsers) -> None:
    demo = commands.add_parser("demo", help="run the controllers on one seeded clutter task; print a table, draw a PNG")
    demo.add_argument("--objects", type=int, default=40, help="number of bottles (default 40)")
    demo.add_argument("--seed", type=int, default=3, help="task seed (default 3)")
    demo.add_argument("--out", default="demo.png", help="where to write the picture (default demo.png)")
    demo.add_argument(
        "--controllers", nargs="+", default=list(DEMO_CONTROLLERS), choices=DEMO_CONTROLLERS,
        help="which controllers to run (dcbf: Do Nothing through the learned filter)",
    )
    demo.add_argument("--barrier", default=DEFAULT_BARRIER, help=f"published barrier for the dcbf filter (default {DEFAULT_BARRIER})")
    demo.set_defaults(run=run_demo_command)


def run_demo_command(args: argparse.Namespace) -> int:
    config = SceneConfig(n_objects=args.objects)
    print(f"dcbf demo: {args.objects} bottles, seed {args.seed}", flush=True)
    rows = run_demo(config, args.seed, tuple(args.controllers), barrier=args.barrier)
    print(format_table(rows))
    print(f"picture: {plot_demo(rows, config, Path(args.out))}")
    return 0


# -- collect ---------------------------------------------------------------------------


def add_collect(commands: Subparsers) -> None:
    parser = commands.add_parser("collect", help="collect episodes into a dataset (its base, or a new delta)")
    parser.add_argument("--out", required=True, help="dataset folder, e.g. datasets/bottles-4")
    add_fields(parser, SceneConfig, only=("n_objects", "area"), flags={"n_objects": "--objects"})
    add_fields(parser, CollectRequest, skip=("scene",), choices={"policy": CONTROLLERS})
    _workers(parser, collect)
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run with the same settings")
    _quiet(parser)
    parser.set_defaults(run=run_collect)


def run_collect(args: argparse.Namespace) -> int:
    config = from_args(SceneConfig, args)
    request = from_args(CollectRequest, args, scene=config.to_dict())
    made_with = (
        f"dcbf collect --out {args.out} --objects {config.n_objects} --area {config.area[0]:g} {config.area[1]:g} "
        f"--episodes {request.episodes} --policy {request.policy} --workers {args.workers} --seed {request.seed}"
    )
    paper_scale = made_with.replace(f"--out {args.out} ", f"--out {args.out.rstrip('/')}-paper ").replace(
        f"--episodes {request.episodes} ", "--episodes 1200 "
    )
    info = {"regenerate": paper_scale if request.episodes < 1200 else made_with}
    entry = collect(args.out, request, workers=args.workers, resume=args.resume, progress=not args.quiet, command=made_with, info=info)
    c = entry["counts"]
    print(
        f"{args.out}: wrote part {entry['id']} ({entry['kind']}): {c['episodes']} episodes, {c['steps']} steps, "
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
    validate.add_argument("path")
    validate.set_defaults(run=run_validate)
    export = sub.add_parser("export-hf", help="write transitions as a Hugging Face dataset")
    export.add_argument("path")
    export.add_argument("--out", required=True)
    export.add_argument("--version", default=None, help="dataset version (default: newest)")
    add_fields(export, TransitionConfig, only=("history", "free_space_keep"))
    export.add_argument("--parquet", action="store_true", help="write transitions.parquet instead")
    export.set_defaults(run=run_export)


def run_validate(args: argparse.Namespace) -> int:
    problems = validate_dataset(args.path)
    for line in problems:
        print(f"{args.path}: {line}")
    if problems:
        print(f"{len(problems)} problem(s) found", file=sys.stderr)
        return 1
    for orphan in orphans(args.path):
        print(f"{args.path}: note: {orphan} is not in the manifest (left by an interrupted writer; ignored)")
    print(f"{args.path}: valid")
    return 0


def run_export(args: argparse.Namespace) -> int:
    dataset = export_hf(args.path, args.out, version=args.version, config=from_args(TransitionConfig, args), parquet=args.parquet)
    print(f"{args.out}: {len(dataset)} transitions ({'parquet' if args.parquet else 'datasets.load_from_disk'})")
    return 0


# -- publish / zoo list ----------------------------------------------------------------


def add_publish(commands: Subparsers) -> None:
    parser = commands.add_parser("publish", help="publish a trained checkpoint as cards/NAME (safetensors + model card)")
    parser.add_argument("checkpoint", help="a Lightning checkpoint written by recipes/train.py")
    parser.add_argument("--name", required=True, help="barrier name, e.g. bottles4-initial")
    cards = default_of(publish, "cards_dir")
    parser.add_argument("--cards-dir", default=cards, help=f"where published barriers live (default {cards})")
    parser.add_argument("--command", default=None, help="the exact training command, recorded in the card")
    parser.add_argument("--summary", default="", help="one paragraph on what the barrier is")
    parser.add_argument("--limitation", action="append", default=[], help="a known limitation (repeatable)")
    margin = default_of(publish, "margin")
    parser.add_argument("--margin", type=float, default=margin, help=f"the filter's acceptance margin written into the card (default {margin}: B >= 0)")
    parser.set_defaults(run=run_publish)


def run_publish(args: argparse.Namespace) -> int:
    folder = publish(
        args.checkpoint, args.name, cards_dir=args.cards_dir, command=args.command, summary=args.summary,
        limitations=args.limitation, margin=args.margin,
    )
    print(f"published {args.name}: {folder}/model.safetensors and {folder}/README.md")
    return 0


def add_zoo(commands: Subparsers) -> None:
    zoo = commands.add_parser("zoo", help="the published barriers")
    sub = zoo.add_subparsers(dest="zoo_command", required=True)
    listing = sub.add_parser("list", help="published barriers with their dataset and headline metrics")
    listing.add_argument("--cards-dir", default=None, help="default: the repository's cards/ (or $DCBF_ZOO_CARDS)")
    listing.set_defaults(run=run_zoo_list)


def run_zoo_list(args: argparse.Namespace) -> int:
    records = list_barriers(args.cards_dir)
    if not records:
        print("no published barriers")
        return 0
    print("| name | dataset | parameters | sigma | val acc safe | val acc unsafe |")
    print("|---|---|---|---|---|---|")
    for record in records:
        e = record.registry_entry()
        print(
            f"| {e['name']} | {e['dataset']} | {e['parameters']} | {e['sigma']} | "
            f"{e.get('acc_safe', float('nan')):.3f} | {e.get('acc_unsafe', float('nan')):.3f} |"
        )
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
    entry = refine(args.dataset, args.barrier, from_args(RefineConfig, args), version=args.version, workers=args.workers, progress=not args.quiet)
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
    entry = relabel(args.dataset, config, workers=args.workers, progress=not args.quiet, command=command)
    if entry is None:
        print(f"{args.dataset}: every label already agrees with the {config.hold}-step hold rule; nothing written")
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
    value_map.add_argument("--objects", type=int, default=40, help="number of bottles (default 40)")
    value_map.add_argument("--seed", type=int, default=0, help="task seed (default 0)")
    push = default_of(plot_value_maps, "push_steps")
    value_map.add_argument("--push-steps", type=int, default=push, help=f"Do Nothing steps first, so bottles are in contact (default {push})")
    value_map.add_argument("--out", default="value-map.png", help="where to write the picture (default value-map.png)")
    value_map.set_defaults(run=run_value_map)


def run_value_map(args: argparse.Namespace) -> int:
    out = plot_value_maps(args.barrier, n_objects=args.objects, seed=args.seed, out=Path(args.out), push_steps=args.push_steps)
    print(f"picture: {out}")
    return 0


# -- calibrate / benchmark -------------------------------------------------------------


def add_calibrate(commands: Subparsers) -> None:
    parser = commands.add_parser("calibrate", help="choose a published barrier's filter margin on validation tasks; write it into the card")
    parser.add_argument("barrier", help="published barrier name or folder")
    add_fields(parser, CalibrationConfig, flags={"counts": "--objects"})
    parser.add_argument("--cards-dir", default=None, help="where published barriers live (default: the package's cards)")
    _workers(parser, calibrate)
    _quiet(parser)
    parser.set_defaults(run=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    config = from_args(CalibrationConfig, args)
    margin, rows = calibrate(args.barrier, config, cards_dir=args.cards_dir, workers=args.workers, progress=not args.quiet)
    _print_table(rows)
    print(f"{args.barrier}: filter margin {margin} written into its card")
    return 0


def add_benchmark(commands: Subparsers) -> None:
    parser = commands.add_parser("benchmark", help="the paper's evaluation: methods x object counts x seeded episodes")
    add_fields(parser, bench.BenchmarkConfig, flags={"counts": "--objects"}, defaults={"methods": None})
    _workers(parser, bench.run_benchmark)
    parser.add_argument("--out", default="docs/benchmark", help="results.jsonl (resumable), tables and plots go here")
    parser.add_argument("--update-cards", action="store_true", help="write each barrier's cells into its card")
    _quiet(parser)
    parser.set_defaults(run=run_benchmark)


def run_benchmark(args: argparse.Namespace) -> int:
    methods = tuple(args.methods or bench.default_methods(args.initial))
    config = from_args(bench.BenchmarkConfig, args, methods=methods)
    out = Path(args.out)
    started = time.perf_counter()
    rows = bench.run_benchmark(config, out, workers=args.workers, progress=not args.quiet)
    wall = time.perf_counter() - started
    cells = bench.summarise(rows, methods, config.counts)
    table = _write_results(cells, rows, config, out)
    print(table)
    for m in methods:
        latency = [c["latency_ms"] for c in cells if c["method"] == m]
        if latency:
            print(f"mean step latency {m}: {', '.join(f'{v:.2f}' for v in latency)} ms at {list(config.counts)} bottles")
    print(f"wall time of this run: {wall / 60:.1f} min ({len(rows)} episodes in {out / 'results.jsonl'})")
    if args.update_cards:
        _update_cards(cells, config)
    return 0


def _write_results(cells: list[dict], rows: list[dict], config, out: Path) -> str:
    """Tables and pictures of a benchmark run into `out`; returns the markdown table."""
    table = bench.markdown_table(cells)
    (out / "results.md").write_text(table + "\n")
    bench.write_csv(cells, out / "results.csv")
    bench.plot_rates(cells, config.methods, out)
    ours = [m for m in config.methods if m.startswith("ours:")] or [m for m in config.methods if m not in ("do_nothing",)][:1]
    pair = ("do_nothing", ours[0])
    n = max(config.counts)
    bench.plot_traces(pair, n, bench.telling_seed(rows, pair, n, config.seed), config.initial, out)
    return table


def _update_cards(cells: list[dict], config) -> None:
    for m in config.methods:
        name = config.initial if m == bench.INITIAL else m.split(":", 1)[1] if m.startswith("ours:") else None
        if name:
            mine = [c for c in cells if c["method"] == m]
            print(f"updated {bench.attach_to_card(name, mine, card_notes(m, cells))}")


COMMANDS = (add_demo, add_collect, add_dataset, add_publish, add_refine, add_relabel, add_plot, add_calibrate, add_benchmark, add_zoo)
