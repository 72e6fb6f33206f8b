"""`python -m dcbf_zoo.cli` is the `dcbf` command."""

import sys

from dcbf_zoo.cli import main

sys.exit(main())
