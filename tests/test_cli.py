import subprocess
import sys

from dcbf_zoo.cli import main


def test_demo_command_prints_a_table_and_writes_the_picture(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--objects", "6", "--seed", "1", "--out", str(out), "--controllers", "do_nothing", "apf"]) == 0
    printed = capsys.readouterr().out
    assert "| Do Nothing |" in printed and "| APF |" in printed and "Back-stepping" not in printed
    assert out.stat().st_size > 10_000


def test_bad_settings_give_one_clear_line(capsys):
    assert main(["demo", "--objects", "0"]) == 2  # refused while parsing
    err = capsys.readouterr().err
    assert err == "dcbf demo: error: argument --objects: got 0; expected a whole number >= 1\n"
    assert main(["demo", "--objects", "500"]) == 2  # refused by SceneConfig: more than the table holds
    err = capsys.readouterr().err
    assert "n_objects=500 is out of range" in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_importing_the_package_is_cheap():
    code = "import sys, dcbf_zoo; print(sorted(m for m in ('mujoco', 'torch', 'lightning', 'zarr', 'ray') if m in sys.modules))"
    printed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert printed.strip() == "[]"


def test_console_script_is_installed():
    from pathlib import Path

    script = Path(sys.executable).parent / "dcbf"
    result = subprocess.run([str(script), "--help"], capture_output=True, text=True, check=True)
    assert "demo" in result.stdout


def test_the_panda_benchmark_writes_arm_columns_and_never_the_sphere_cards(tmp_path, capsys):
    out = tmp_path / "bench"
    args = ["benchmark", "--robot", "panda", "--methods", "do_nothing", "--objects", "4", "--episodes", "1", "--out", str(out), "--quiet"]
    assert main([*args, "--update-cards"]) == 2
    assert "--update-cards with --robot panda" in capsys.readouterr().err and not out.exists()
    assert main(args) == 0
    assert "| arm contacts (% of steps) | median tracking error (mm) |" in (out / "results.md").read_text()
    assert (out / "safe_and_reach.png").stat().st_size > 10_000
