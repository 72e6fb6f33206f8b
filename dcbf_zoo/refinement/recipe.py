"""The refinement recipe's command line: a LoopConfig from YAML and flags, as `recipes/train.py` reads its own.

    python recipes/refine.py --config recipes/configs/bottles4_hold10_refine_s0.01.yaml [--publish]
    python recipes/refine.py --config ... --refine.samples=20 --rounds=2     # any field, nested by dots
    python recipes/refine.py --config ... --print_config                      # the resolved config as YAML

Every field of LoopConfig and of its nested RefineConfig, FinetuneConfig and EvalConfig is an
option, with the field's docstring as help; the defaults are the dataclasses'.
"""

from __future__ import annotations

import sys
from dataclasses import fields
from typing import Any

from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentParser, set_parsing_settings

from dcbf_zoo.refinement.loop import LoopConfig, run_loop
from dcbf_zoo.refinement.publishing import publish_best


def build_parser() -> ArgumentParser:
    set_parsing_settings(docstring_parse_attribute_docstrings=True)
    parser = ArgumentParser(prog="recipes/refine.py", description="Refine a barrier for R rounds, then publish the best round.")
    parser.add_argument("--config", action=ActionConfigFile, help="a YAML file of LoopConfig fields")
    parser.add_class_arguments(LoopConfig, nested_key=None, fail_untyped=True)
    parser.add_argument("--publish", action=ActionYesNo, default=False, help="publish the best round into your own zoo, where dcbf publish writes (dcbf zoo shows it)")
    return parser


def parse(args: list[str] | None = None) -> tuple[LoopConfig, bool, Any]:
    """The loop's config, whether to publish, and the parsed namespace."""
    parser = build_parser()
    namespace = parser.parse_args(args)
    built = parser.instantiate(namespace)
    config = LoopConfig(**{f.name: built[f.name] for f in fields(LoopConfig)})
    return config, bool(namespace.publish), namespace


def main(args: list[str] | None = None) -> None:
    config, publish, namespace = parse(args)
    state = run_loop(config)
    if publish:  # the command as given, overrides and all, so that the card's command reruns it
        given = list(sys.argv[1:] if args is None else args)
        command = " ".join(["python recipes/refine.py", *given])
        print(f"published {publish_best(config, state, command=command)}")
