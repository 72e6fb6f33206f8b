"""The wheel carries the zoo: the repository's published barriers (`cards/`) and its sample
dataset (`datasets/bottles-4`) are copied into the package as `dcbf_zoo/_shipped/` when a wheel
is built, where `dcbf_zoo.places` finds them. Everything else is in pyproject.toml.

An editable install copies nothing: a checkout reads `cards/` and `datasets/` where they are.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
SHIPPED = ("cards", "datasets/bottles-4")
"""Folders of the repository, copied to the same place under dcbf_zoo/_shipped/."""
LEFT_OUT = shutil.ignore_patterns(".lock", ".staging", ".tmp", "*.tmp", "__pycache__")
"""What a dataset writer may leave beside its committed parts."""


class BuildWithZoo(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "dcbf_zoo" / "_shipped"
        for folder in SHIPPED:
            if not (ROOT / folder).is_dir():
                raise SystemExit(f"setup.py: {ROOT / folder} is missing; the wheel ships it (a full clone has it)")
            shutil.copytree(ROOT / folder, target / folder, ignore=LEFT_OUT, dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildWithZoo})
