"""Refine a barrier for R rounds: refine -> fine-tune -> measure, then publish the best round.

    python recipes/refine.py --config recipes/configs/bottles4_refine_s0.01.yaml [--publish]

Resumable: rerun the same command after an interruption and finished rounds are kept.
"""

import argparse
from pathlib import Path

import yaml

from dcbf_zoo.refinement.loop import LoopConfig, run_loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--publish", action="store_true", help="publish the best round as cards/<name>")
    args = parser.parse_args()
    config = LoopConfig.from_dict(yaml.safe_load(Path(args.config).read_text()))
    state = run_loop(config)
    if args.publish:
        from dcbf_zoo.refinement.publishing import publish_best

        print(f"published {publish_best(config, state, command=f'python recipes/refine.py --config {args.config} --publish')}")


if __name__ == "__main__":
    main()
