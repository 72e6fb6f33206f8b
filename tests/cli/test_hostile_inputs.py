"""`dcbf` under input meant to break it (issue 25): each is refused in one line, quickly, before
any work, and never while holding a dataset's lock; Ctrl-C at any moment is the one line too."""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from dcbf_zoo.cli import main
from dcbf_zoo.data.store import writer_lock

DCBF = Path(sys.executable).parent / "dcbf"
needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason='ray is not installed: pip install "dcbf_zoo[ray]"')


def one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


# -- render --fps ----------------------------------------------------------------------


@pytest.mark.parametrize("fps", ["-1", "0", "nan", "inf", "fast"])
def test_a_frame_rate_that_is_not_positive_is_refused_while_parsing(fps, tmp_path, capsys):
    out = tmp_path / "render.mp4"
    assert main(["render", "--objects", "4", "--fps", fps, "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert line.startswith("dcbf render: error: argument --fps: got ") and "expected a" in line and "> 0" in line
    assert not out.exists()


# -- a Ray address where nothing answers -----------------------------------------------


@needs_ray
@pytest.mark.parametrize("command", [["collect", "--out", "{tmp}/ds", "--objects", "4", "--episodes", "2"], ["benchmark", "--methods", "do_nothing", "--objects", "4", "--episodes", "1", "--out", "{tmp}/bench"]])
def test_a_ray_address_where_nothing_listens_is_one_line_within_the_timeout(command, tmp_path):
    argv = [str(DCBF), *(a.format(tmp=tmp_path) for a in command), "--executor", "ray", "--address", "127.0.0.1:1", "--connect-timeout", "3", "--quiet"]
    started = time.monotonic()
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert time.monotonic() - started < 60
    assert done.returncode == 2, done.stderr
    line = one_line(done.stderr)
    assert "could not reach Ray at 127.0.0.1:1 within 3 s" in line and "--connect-timeout" in line
    assert not (tmp_path / "ds").exists() and not (tmp_path / "bench").exists()  # refused before any folder or lock


@needs_ray
def test_no_dataset_lock_is_held_while_connecting_to_ray(dataset):
    """A listener that accepts and says nothing: Ray waits on it, and meanwhile another writer of
    the dataset must be able to take its lock."""
    with socket.create_server(("0.0.0.0", 0)) as silent:
        port = silent.getsockname()[1]
        argv = [str(DCBF), "collect", "--out", str(dataset), "--objects", "4", "--episodes", "2", "--executor", "ray", "--address", f"127.0.0.1:{port}", "--quiet"]
        run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            silent.settimeout(90)
            silent.accept()  # the command is connecting now
            time.sleep(2)  # and stays connecting: Ray retries for minutes
            assert run.poll() is None, run.communicate()
            with writer_lock(dataset):  # DatasetLockedError if the command held it
                pass
        finally:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()


def test_a_connect_timeout_that_is_not_positive_is_refused_while_parsing(tmp_path, capsys):
    assert main(["collect", "--out", str(tmp_path / "ds"), "--executor", "ray", "--connect-timeout", "0"]) == 2
    assert "argument --connect-timeout: got 0; expected a finite number > 0" in one_line(capsys.readouterr().err)


# -- Ctrl-C while the command is still loading -------------------------------------------

INTERRUPTING = textwrap.dedent(
    """
    import os, signal, sys

    # a run launched in the background (nohup, CI) leaves SIGINT ignored, and a child inherits it
    signal.signal(signal.SIGINT, signal.default_int_handler)

    class Interrupt:
        '''Ctrl-C as the import of module sys.argv[1] begins: a real SIGINT, at a moment chosen exactly.'''
        def find_spec(self, name, path=None, target=None):
            if name == sys.argv[1]:
                sys.meta_path.remove(self)
                os.kill(os.getpid(), signal.SIGINT)
            return None

    sys.meta_path.insert(0, Interrupt())
    from dcbf_zoo.cli import main
    sys.exit(main(sys.argv[2:]))
    """
)


@pytest.mark.parametrize("module", ["dcbf_zoo.cli.commands", "dcbf_zoo.data.collect", "dcbf_zoo.evaluation.benchmark", "mujoco"])
def test_ctrl_c_while_the_commands_load_is_one_line(module, tmp_path):
    argv = [sys.executable, "-c", INTERRUPTING, module, "collect", "--out", str(tmp_path / "ds"), "--episodes", "1", "--quiet"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 130, done.stderr
    assert one_line(done.stderr) == "dcbf: interrupted; stopped before starting, nothing written"
    assert not (tmp_path / "ds").exists()


# -- benchmark of a barrier that is not in the zoo -------------------------------------


@pytest.mark.parametrize("extra", [["--update-cards"], [], ["--suite", "generalisation"]], ids=["update-cards", "plain", "suite"])
def test_a_benchmark_of_an_unknown_barrier_is_refused_before_any_episode(extra, tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["benchmark", "--methods", "do_nothing", "ours:no-such-barrier", "--objects", "4", "--episodes", "1", "--out", str(out), "--quiet", *extra]
    assert main(argv) == 2
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert line.startswith("dcbf benchmark: error: no published barrier 'no-such-barrier': not one of [")
    assert "'bottles4-initial'" in line and "'mixed-refined'" in line  # the zoo's barriers, listed
    assert captured.out == "" and not out.exists()
