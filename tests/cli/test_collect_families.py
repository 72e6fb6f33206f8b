"""`dcbf collect --family`: one part per family; a sample's card names the command for the full dataset."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dcbf_zoo.data import open_dataset
from dcbf_zoo.sim.families import family

REPO = Path(__file__).resolve().parents[2]


def test_collect_writes_one_part_per_family_and_the_regenerate_command(tmp_path):
    full = "dcbf collect --out datasets/full --family thin-tall shelf --episodes 200"
    args = ["collect", "--out", "ds", "--family", "thin-tall", "shelf", "--objects", "6", "--area", "0.6", "0.6",
            "--episodes", "1", "--workers", "1", "--seed", "5", "--quiet", "--regenerate", full]
    done = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "wrote part base (base) of family thin-tall" in done.stdout and "wrote part r001 (episodes) of family shelf" in done.stdout
    version = open_dataset(tmp_path / "ds")
    assert [p.scene_config for p in version.parts] == [family(name, n_objects=6, area=(0.6, 0.6)) for name in ("thin-tall", "shelf")]
    assert [p.entry["producer"]["seed"] for p in version.parts] == [5, 6]
    card = (tmp_path / "ds" / "README.md").read_text()
    assert "This is a sample; the full dataset comes from:" in card and full in card


def test_the_geometry_recipe_config_parses_with_its_features():
    config = REPO / "recipes" / "configs" / "mixed_initial.yaml"
    done = subprocess.run(
        [sys.executable, str(REPO / "recipes" / "train.py"), "fit", "--config", str(config), "--print_config"],
        capture_output=True, text=True, cwd=REPO, timeout=120,
    )
    assert done.returncode == 0, done.stderr[-1500:]
    assert "  barrier:\n    object_features:\n    - x\n    - y\n    - dz\n    - tilt\n    - radius\n    - height\n    - push" in done.stdout
