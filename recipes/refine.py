"""Refine a barrier for R rounds: refine -> fine-tune -> measure, then publish the best round.

    python recipes/refine.py --config recipes/configs/bottles4_hold10_refine_s0.01.yaml [--publish]
    python recipes/refine.py --config ... --refine.samples=20 --print_config

Resumable: rerun the same command after an interruption and finished rounds are kept.
"""

from dcbf_zoo.refinement.recipe import main

if __name__ == "__main__":
    main()
