"""The wheel carries its zoo: built from the source tree, installed into a fresh virtual environment
outside the repository, `dcbf zoo`, `load_barrier(NAME)`, `open_dataset("bottles-4")` and a
rendered `dcbf demo` work with nothing of the checkout in reach.

The fresh environment gets the wheel only (`--no-deps --no-index`); its dependencies are this
environment's, reached through a `.pth` file, so the test needs no network. It takes ~30 s.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import imageio.v2 as imageio
import pytest

ROOT = Path(__file__).resolve().parents[1]
LEFT_BEHIND = shutil.ignore_patterns(
    ".git", ".venv", "venv", "build", "dist", "runs", "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis",
    "lightning_logs", "demo.png", "demo.mp4", "render.mp4",
)
NAME = "bottles4-hold10-refined-s0.01"


def run(args, **settings) -> subprocess.CompletedProcess:
    done = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300, **settings)
    assert done.returncode == 0, f"{' '.join(map(str, args))}\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python, dcbf, environment, folder to run in) of a fresh venv holding only the built wheel."""
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    shutil.copytree(ROOT, source, ignore=LEFT_BEHIND, symlinks=True)  # the build writes build/ into its tree
    # with setuptools at hand, build with it (no network); else pip fetches the build backend
    isolation = ["--no-build-isolation"] if importlib.util.find_spec("setuptools") else []
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w", tmp / "dist", source])
    (wheel,) = (tmp / "dist").glob("dcbf_zoo-*.whl")
    venv = tmp / "fresh"
    run([sys.executable, "-m", "venv", "--without-pip", venv])
    python = venv / "bin" / "python"
    site = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "_dependencies.pth").write_text("\n".join(sorted(ours)) + "\n")  # after the venv's own folder: the wheel wins
    run([sys.executable, "-m", "pip", "--python", python, "install", "-q", "--no-deps", "--no-index", wheel])
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    environment = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "DCBF_ZOO_CARDS", "DCBF_ZOO_DATASETS")}
    environment.update(XDG_DATA_HOME=str(tmp / "xdg"), DCBF_ZOO_CACHE=str(tmp / "cache"))
    return python, venv / "bin" / "dcbf", environment, elsewhere, wheel


def test_the_wheel_holds_the_zoo_and_the_sample_dataset(installed):
    *_, wheel = installed
    names = zipfile.ZipFile(wheel).namelist()
    cards = sorted(n.split("/")[3] for n in names if n.startswith("dcbf_zoo/_shipped/cards/") and n.endswith("/model.safetensors"))
    assert cards == sorted(p.name for p in (ROOT / "cards").iterdir() if (p / "model.safetensors").is_file())
    assert "dcbf_zoo/_shipped/datasets/bottles-4/manifest.json" in names
    assert not any("/.lock" in n or "/.staging/" in n for n in names)


def test_zoo_list_loads_every_shipped_barrier_from_the_installed_package(installed):
    python, dcbf, environment, elsewhere, _ = installed
    out = run([dcbf, "zoo"], cwd=elsewhere, env=environment).stdout
    assert out.count("| bottles4-") == 6 and f"| {NAME} | bottles-4@r009 |" in out
    shipped = Path(python).parents[1]
    assert "_shipped/cards" in out and str(shipped) in out and str(ROOT) not in out


def test_load_barrier_and_open_dataset_by_name_outside_the_repository(installed):
    python, _, environment, elsewhere, _ = installed
    script = (
        "import dcbf_zoo\n"
        f"barrier = dcbf_zoo.load_barrier({NAME!r})\n"
        "version = dcbf_zoo.open_dataset('bottles-4')\n"
        "print(dcbf_zoo.__file__); print(barrier.record.name); print(version.root); print(version.version)\n"
    )
    package, name, root, version = run([python, "-c", script], cwd=elsewhere, env=environment).stdout.split()
    venv = str(Path(python).parents[1])
    assert package.startswith(venv) and root.startswith(venv) and not package.startswith(str(ROOT))
    assert name == NAME and version == "r015"


def test_a_rendered_demo_runs_from_the_wheel(installed):
    _, dcbf, environment, elsewhere, _ = installed
    args = ["demo", "--objects", "6", "--seed", "3", "--controllers", "do_nothing", "dcbf", "--out", "demo.png", "--video", "demo.mp4"]
    out = run([dcbf, *args], cwd=elsewhere, env=environment).stdout
    assert "| DCBF filter |" in out and "video: demo.mp4" in out
    frames = [frame for frame in imageio.get_reader(elsewhere / "demo.mp4")]
    assert len(frames) > 20 and frames[0].shape[1] == 640 and (frames[0] != frames[-1]).any()
    assert (elsewhere / "demo.png").stat().st_size > 20_000
