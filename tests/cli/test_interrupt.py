"""Ctrl-C during a collection with worker processes: one line, exit 130, and --resume finishes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from dcbf_zoo.cli import main

DCBF = Path(sys.executable).parent / "dcbf"


def _wait_for_staged(run: subprocess.Popen, staged: Path, count: int, limit_s: float = 60.0) -> None:
    deadline = time.monotonic() + limit_s
    while len(list(staged.glob("*/episode_*.npz"))) < count:
        assert run.poll() is None, "the collection ended before it could be interrupted"
        assert time.monotonic() < deadline, f"fewer than {count} episodes staged after {limit_s} s"
        time.sleep(0.01)


def test_ctrl_c_keeps_the_finished_episodes_and_resume_finishes_the_run(tmp_path):
    out = tmp_path / "collected"
    # enough episodes that the run cannot finish between the second staged one and the signal, however
    # loaded the machine is (at about 20 episodes/s, 40 once did)
    argv = [str(DCBF), "collect", "--out", str(out), "--objects", "4", "--episodes", "200", "--workers", "2"]
    # a session of its own, so that the signal can go to the whole group as a terminal's Ctrl-C does
    # and Ctrl-C's default handling in it whatever this process has (a child inherits an ignored SIGINT,
    # and Python then installs no KeyboardInterrupt handler of its own)
    run = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler),
    )
    try:
        _wait_for_staged(run, out / ".staging", 2)
        os.killpg(run.pid, signal.SIGINT)
        _, err = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 130, err
    assert "Traceback" not in err and "Error" not in err
    lines = [line for line in err.replace("\r", "\n").split("\n") if line.strip()]
    # the progress bar's lines (how many depends on the load: it may redraw as the signal lands), then ours
    assert all(line.startswith("collect ") for line in lines[:-1]), err
    assert lines[-1].startswith("dcbf collect: interrupted; finished episodes stay staged in " + str(out / ".staging"))
    assert "--resume" in lines[-1]

    finished = subprocess.run([*argv, "--resume", "--quiet"], capture_output=True, text=True, timeout=120)
    assert finished.returncode == 0, finished.stderr
    assert main(["dataset", "validate", "--dataset", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["parts"][0]["counts"]["episodes"] == 200 and not list((out / ".staging").glob("*/episode_*.npz"))
