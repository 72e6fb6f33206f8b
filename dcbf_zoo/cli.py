"""The `dcbf` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _demo(args: argparse.Namespace) -> int:
    from dcbf_zoo.evaluation.demo import DEFAULT_BARRIER, format_table, plot_demo, run_demo
    from dcbf_zoo.sim.config import SceneConfig

    config = SceneConfig(n_objects=args.objects)
    print(f"dcbf demo: {args.objects} bottles, seed {args.seed}", flush=True)
    rows = run_demo(config, args.seed, tuple(args.controllers), barrier=args.barrier or DEFAULT_BARRIER)
    print(format_table(rows))
    out = plot_demo(rows, config, Path(args.out))
    print(f"picture: {out}")
    return 0


def _collect(args: argparse.Namespace) -> int:
    from dcbf_zoo.data.collect import CollectRequest, collect
    from dcbf_zoo.sim.config import SceneConfig

    scene = {"n_objects": args.objects}
    if args.area:
        scene["area"] = tuple(args.area)
    config = SceneConfig(**scene)
    request = CollectRequest(scene=config.to_dict(), policy=args.policy, episodes=args.episodes, seed=args.seed)
    area = f" --area {config.area[0]:g} {config.area[1]:g}"
    made_with = (
        f"dcbf collect --out {args.out} --objects {args.objects}{area} --episodes {args.episodes} "
        f"--policy {args.policy} --workers {args.workers} --seed {args.seed}"
    )
    paper_scale = made_with.replace(f"--out {args.out} ", f"--out {args.out.rstrip('/')}-paper ").replace(
        f"--episodes {args.episodes} ", "--episodes 1200 "
    )
    info = {"regenerate": paper_scale} if args.episodes < 1200 else {"regenerate": made_with}
    entry = collect(
        args.out, request, workers=args.workers, resume=args.resume, progress=not args.quiet, command=made_with, info=info
    )
    c = entry["counts"]
    print(
        f"{args.out}: wrote part {entry['id']} ({entry['kind']}): {c['episodes']} episodes, {c['steps']} steps, "
        f"{c['transitions']} transitions, {c['unsafe']} unsafe"
    )
    return 0


def _dataset_info(args: argparse.Namespace) -> int:
    from dcbf_zoo.data.info import format_info

    print(format_info(args.path))
    return 0


def _dataset_validate(args: argparse.Namespace) -> int:
    from dcbf_zoo.data.validate import orphans, validate_dataset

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


def _dataset_export(args: argparse.Namespace) -> int:
    from dcbf_zoo.data.export import export_hf
    from dcbf_zoo.data.transitions import TransitionConfig

    config = TransitionConfig(history=args.history, free_space_keep=args.free_space_keep)
    dataset = export_hf(args.path, args.out, version=args.version, config=config, parquet=args.parquet)
    print(f"{args.out}: {len(dataset)} transitions ({'parquet' if args.parquet else 'datasets.load_from_disk'})")
    return 0


def _publish(args: argparse.Namespace) -> int:
    from dcbf_zoo.zoo.publish import publish

    folder = publish(
        args.checkpoint,
        args.name,
        cards_dir=args.cards_dir,
        command=args.command,
        summary=args.summary or "",
        limitations=args.limitation,
        margin=args.margin,
    )
    print(f"published {args.name}: {folder}/model.safetensors and {folder}/README.md")
    return 0


def _zoo_list(args: argparse.Namespace) -> int:
    from dcbf_zoo.zoo.load import list_barriers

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


def _refine(args: argparse.Namespace) -> int:
    from dcbf_zoo.refinement import RefineConfig, refine

    config = RefineConfig(
        band=args.band, steps=args.steps, samples=args.samples, mode=args.mode, seed=args.seed, branches=args.branches,
        hold=args.hold,
    )
    entry = refine(args.dataset, args.barrier, config, version=args.version, workers=args.workers, progress=not args.quiet)
    c = entry["counts"]
    print(
        f"{args.dataset}: wrote delta {entry['id']}: {entry['producer']['selected']} states re-simulated, {c['steps']} steps, "
        f"{c['transitions']} transitions, {c['unsafe']} unsafe"
    )
    return 0


def _relabel(args: argparse.Namespace) -> int:
    from dcbf_zoo.data.relabel import HoldLabelConfig, relabel

    command = f"dcbf relabel --dataset {args.dataset} --hold {args.hold} --workers {args.workers}"
    entry = relabel(args.dataset, HoldLabelConfig(hold=args.hold), workers=args.workers, progress=not args.quiet, command=command)
    if entry is None:
        print(f"{args.dataset}: every label already agrees with the {args.hold}-step hold rule; nothing written")
        return 0
    p = entry["producer"]
    print(
        f"{args.dataset}: wrote labels delta {entry['id']}: {p['to_unsafe']} samples now unsafe, {p['to_safe']} now safe; "
        f"{p['hold_unsafe']} of {p['labelled']} transitions unsafe by the hold rule"
    )
    return 0


def _value_map(args: argparse.Namespace) -> int:
    from dcbf_zoo.evaluation.value_map import plot_value_maps

    out = plot_value_maps(args.barrier, n_objects=args.objects, seed=args.seed, out=Path(args.out), push_steps=args.push_steps)
    print(f"picture: {out}")
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from dcbf_zoo.evaluation.calibrate import CalibrationConfig, calibrate

    config = CalibrationConfig(margins=tuple(args.margins), counts=tuple(args.objects), episodes=args.episodes, seed=args.seed)
    margin, rows = calibrate(args.barrier, config, cards_dir=args.cards_dir, workers=args.workers, progress=not args.quiet)
    keys = list(rows[0].keys())
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print("| " + " | ".join(str(row[k]) for k in keys) + " |")
    print(f"{args.barrier}: filter margin {margin} written into its card")
    return 0


def _benchmark(args: argparse.Namespace) -> int:
    import time

    from dcbf_zoo.evaluation.benchmark import (
        DEFAULT_INITIAL,
        BenchmarkConfig,
        default_methods,
        markdown_table,
        plot_rates,
        plot_traces,
        run_benchmark,
        telling_seed,
        summarise,
        write_csv,
    )

    initial = args.initial or DEFAULT_INITIAL
    methods = tuple(args.methods or default_methods(initial))
    config = BenchmarkConfig(
        methods=methods,
        counts=tuple(args.objects),
        episodes=args.episodes,
        oracle_episodes=args.oracle_episodes,
        seed=args.seed,
        initial=initial,
    )
    out = Path(args.out)
    started = time.perf_counter()
    rows = run_benchmark(config, out, workers=args.workers, progress=not args.quiet)
    wall = time.perf_counter() - started
    cells = summarise(rows, methods, config.counts)
    table = markdown_table(cells)
    (out / "results.md").write_text(table + "\n")
    write_csv(cells, out / "results.csv")
    plot_rates(cells, methods, out)
    ours = [m for m in methods if m.startswith("ours:")] or [m for m in methods if m not in ("do_nothing",)][:1]
    pair = ("do_nothing", ours[0])
    n = max(config.counts)
    plot_traces(pair, n, telling_seed(rows, pair, n, config.seed), config.initial, out)
    print(table)
    latency = {m: [c["latency_ms"] for c in cells if c["method"] == m] for m in methods}
    for m in methods:
        if latency[m]:
            print(f"mean step latency {m}: {', '.join(f'{v:.2f}' for v in latency[m])} ms at {list(config.counts)} bottles")
    print(f"wall time of this run: {wall / 60:.1f} min ({len(rows)} episodes in {out / 'results.jsonl'})")
    if args.update_cards:
        from dcbf_zoo.evaluation.targets import card_notes
        from dcbf_zoo.evaluation.benchmark import INITIAL, attach_to_card

        for m in methods:
            name = config.initial if m == INITIAL else m.split(":", 1)[1] if m.startswith("ours:") else None
            if name:
                mine = [c for c in cells if c["method"] == m]
                print(f"updated {attach_to_card(name, mine, card_notes(m, cells))}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dcbf_zoo.control.baselines import CONTROLLERS
    from dcbf_zoo.evaluation.demo import DEMO_CONTROLLERS

    parser = argparse.ArgumentParser(prog="dcbf", description="Dense Contact Barrier Functions: datasets, barriers, filters.")
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="run the controllers on one seeded clutter task; print a table, draw a PNG")
    demo.add_argument("--objects", type=int, default=40, help="number of bottles (default 40)")
    demo.add_argument("--seed", type=int, default=3, help="task seed (default 3)")
    demo.add_argument("--out", default="demo.png", help="where to write the picture (default demo.png)")
    demo.add_argument(
        "--controllers", nargs="+", default=list(DEMO_CONTROLLERS), choices=DEMO_CONTROLLERS,
        help="which controllers to run (dcbf: Do Nothing through the learned filter)",
    )
    demo.add_argument("--barrier", default=None, help="published barrier for the dcbf filter (default bottles4-hold10-refined-s0.01)")
    demo.set_defaults(run=_demo)

    collect = commands.add_parser("collect", help="collect episodes into a dataset (its base, or a new delta)")
    collect.add_argument("--out", required=True, help="dataset folder, e.g. datasets/bottles-4")
    collect.add_argument("--objects", type=int, default=4, help="bottles per scene (default 4)")
    collect.add_argument("--area", type=float, nargs=2, metavar=("X", "Y"), help="bottle area in metres (default 1.0 1.0)")
    collect.add_argument("--episodes", type=int, required=True, help="number of episodes")
    collect.add_argument("--policy", default="backstep", choices=CONTROLLERS, help="collection policy (default backstep)")
    collect.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    collect.add_argument("--seed", type=int, default=0, help="seed of the run; episode k uses a seed derived from it")
    collect.add_argument("--resume", action="store_true", help="continue an interrupted run with the same settings")
    collect.add_argument("--quiet", action="store_true", help="no progress bar")
    collect.set_defaults(run=_collect)

    dataset = commands.add_parser("dataset", help="inspect, check and export datasets")
    dataset_commands = dataset.add_subparsers(dest="dataset_command", required=True)
    info = dataset_commands.add_parser("info", help="versions, counts and safe/unsafe balance")
    info.add_argument("path")
    info.set_defaults(run=_dataset_info)
    validate = dataset_commands.add_parser("validate", help="check a dataset; one line per problem, non-zero exit if any")
    validate.add_argument("path")
    validate.set_defaults(run=_dataset_validate)
    export = dataset_commands.add_parser("export-hf", help="write transitions as a Hugging Face dataset")
    export.add_argument("path")
    export.add_argument("--out", required=True)
    export.add_argument("--version", default=None, help="dataset version (default: newest)")
    export.add_argument("--history", type=int, default=10, help="history length T (default 10)")
    export.add_argument("--free-space-keep", type=float, default=0.1, help="fraction of free-space samples kept")
    export.add_argument("--parquet", action="store_true", help="write transitions.parquet instead")
    export.set_defaults(run=_dataset_export)

    publish = commands.add_parser("publish", help="publish a trained checkpoint as cards/NAME (safetensors + model card)")
    publish.add_argument("checkpoint", help="a Lightning checkpoint written by recipes/train.py")
    publish.add_argument("--name", required=True, help="barrier name, e.g. bottles4-initial")
    publish.add_argument("--cards-dir", default="cards", help="where published barriers live (default cards)")
    publish.add_argument("--command", default=None, help="the exact training command, recorded in the card")
    publish.add_argument("--summary", default=None, help="one paragraph on what the barrier is")
    publish.add_argument("--limitation", action="append", default=[], help="a known limitation (repeatable)")
    publish.add_argument(
        "--margin", type=float, default=0.0, help="the filter's acceptance margin written into the card (default 0: B >= 0)"
    )
    publish.set_defaults(run=_publish)

    refine = commands.add_parser("refine", help="one refinement round: re-simulate near-boundary states, write a delta")
    refine.add_argument("--dataset", required=True, help="dataset folder")
    refine.add_argument("--version", default=None, help="version to refine (default: newest)")
    refine.add_argument("--barrier", required=True, help="published barrier name or folder, or a training .ckpt")
    refine.add_argument("--band", type=float, default=0.05, help="|B| <= band selects near-boundary samples (default 0.05)")
    refine.add_argument("--steps", type=int, default=4, help="safest-control steps per state (default 4)")
    refine.add_argument("--samples", type=int, default=200, help="states to re-simulate (default 200)")
    refine.add_argument("--mode", default="both", choices=("both", "unsafe-only", "safe-only"))
    refine.add_argument("--branches", type=int, default=1, help="re-simulations per state; >1 adds counterfactual first moves")
    refine.add_argument(
        "--hold", type=int, default=0, help="label new steps by H steps of standing still (as dcbf relabel); 0: one step ahead"
    )
    refine.add_argument("--workers", type=int, default=1)
    refine.add_argument("--seed", type=int, default=0)
    refine.add_argument("--quiet", action="store_true", help="no progress bar")
    refine.set_defaults(run=_refine)

    relabel = commands.add_parser(
        "relabel", help="label every transition by a stand-still look-ahead; write the changes as a labels delta"
    )
    relabel.add_argument("--dataset", required=True, help="dataset folder (its newest version is relabelled)")
    relabel.add_argument("--hold", type=int, default=10, help="control steps of standing still after each move (default 10)")
    relabel.add_argument("--workers", type=int, default=1)
    relabel.add_argument("--quiet", action="store_true", help="no progress bar")
    relabel.set_defaults(run=_relabel)

    plot = commands.add_parser("plot", help="pictures")
    plot_commands = plot.add_subparsers(dest="plot_command", required=True)
    value_map = plot_commands.add_parser("value-map", help="B_global over end-effector positions for one scene")
    value_map.add_argument("--barrier", action="append", required=True, help="barrier name or folder (repeat to compare)")
    value_map.add_argument("--objects", type=int, default=40)
    value_map.add_argument("--seed", type=int, default=0)
    value_map.add_argument("--push-steps", type=int, default=0, help="Do Nothing steps first, so bottles are in contact")
    value_map.add_argument("--out", default="value-map.png")
    value_map.set_defaults(run=_value_map)

    cal = commands.add_parser(
        "calibrate", help="choose a published barrier's filter margin on validation tasks; write it into the card"
    )
    cal.add_argument("barrier", help="published barrier name or folder")
    cal.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.02, 0.04, 0.06, 0.08, 0.1])
    cal.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    cal.add_argument("--episodes", type=int, default=30, help="validation tasks per bottle count (default 30)")
    cal.add_argument("--seed", type=int, default=20_000, help="validation tasks are seed + k (the benchmark's start at 10000)")
    cal.add_argument("--cards-dir", default=None, help="where published barriers live (default: the package's cards)")
    cal.add_argument("--workers", type=int, default=2)
    cal.add_argument("--quiet", action="store_true")
    cal.set_defaults(run=_calibrate)

    bench = commands.add_parser("benchmark", help="the paper's evaluation: methods x object counts x seeded episodes")
    bench.add_argument("--methods", nargs="+", default=None, help="default: baselines, initial, ours:<each refined barrier>, oracle")
    bench.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    bench.add_argument(
        "--initial", default=None, help="the barrier called Initial (default bottles4-hold10-initial); Ours are those refined from it"
    )
    bench.add_argument("--episodes", type=int, default=100)
    bench.add_argument("--oracle-episodes", type=int, default=20)
    bench.add_argument("--seed", type=int, default=10_000, help="episode k of every cell is task seed + k")
    bench.add_argument("--workers", type=int, default=2)
    bench.add_argument("--out", default="docs/benchmark", help="results.jsonl (resumable), tables and plots go here")
    bench.add_argument("--update-cards", action="store_true", help="write each barrier's cells into its card")
    bench.add_argument("--quiet", action="store_true")
    bench.set_defaults(run=_benchmark)

    zoo = commands.add_parser("zoo", help="the published barriers")
    zoo_commands = zoo.add_subparsers(dest="zoo_command", required=True)
    listing = zoo_commands.add_parser("list", help="published barriers with their dataset and headline metrics")
    listing.add_argument("--cards-dir", default=None, help="default: the repository's cards/ (or $DCBF_ZOO_CARDS)")
    listing.set_defaults(run=_zoo_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from dcbf_zoo.data.format import DatasetError

    try:
        return args.run(args)
    except (ValueError, DatasetError) as error:  # bad settings or data: one clear line, no traceback
        print(f"dcbf {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
