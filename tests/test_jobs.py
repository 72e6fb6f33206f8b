"""The executor (`dcbf_zoo.jobs`): local worker processes and Ray give the same runs, byte for byte;
a Ray worker killed mid-run is retried, or stops the run so that a resume completes it; Ray stays
optional."""

from __future__ import annotations

import importlib.util
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import job_functions as jf
from factories import tiny_request

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect, episode_seed
from dcbf_zoo.data.format import STAGING_DIR
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, run_benchmark
from dcbf_zoo import jobs
from dcbf_zoo.jobs import Executor, ExecutorError, ray_session, run_jobs
from dcbf_zoo.sim import SceneConfig

pytestmark = pytest.mark.xdist_group("ray")
"""`make test` runs the suite on two workers (pytest-xdist, --dist loadgroup): these tests, which
start Ray instances and kill its workers, run one after another on one worker (and first:
tests/conftest.py), beside at most one other Ray instance (`benchmarks/throughput.py ray`'s)."""

REPO = Path(__file__).resolve().parents[1]
HAS_RAY = importlib.util.find_spec("ray") is not None
needs_ray = pytest.mark.skipif(not HAS_RAY, reason='ray is not installed: pip install "dcbf_zoo[ray]" (make setup installs it)')
RAY = Executor("ray")
DENSE = SceneConfig(n_objects=40, area=(1.0, 1.0)).to_dict()
"""Episodes of 0.2-0.5 s: long enough to kill a worker in the middle of one."""
TIMING = ("wall_s", "step_latency_ms")
"""The benchmark's measured times: the only fields of a row that differ from run to run."""


@pytest.fixture(scope="module")
def ray_instance():
    """One local Ray instance with 2 CPUs for this module, started as a command starts it. Its
    workers inherit the environment, so PYTHONPATH lets them import the tests' job functions."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(REPO / "tests"), os.environ.get("PYTHONPATH")])))
        ray = ray_session(RAY, workers=2)
    assert ray.cluster_resources()["CPU"] == 2
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def dense_local(tmp_path_factory) -> tuple[CollectRequest, dict[str, bytes]]:
    """Six 40-bottle episodes collected by the local pool: the part a faulty Ray run must match."""
    request, root = CollectRequest(scene=DENSE, episodes=6, seed=3), tmp_path_factory.mktemp("local") / "ds"
    collect(root, request, workers=2, progress=False)
    return request, part_files(root)


def part_files(root: Path) -> dict[str, bytes]:
    """Every file of a dataset's parts; the parts' creation times (their only clock reading) left out."""
    files = {}
    for path in sorted((root / "parts").rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            if path.name == "zarr.json":
                meta = json.loads(data)
                meta.get("attributes", {}).pop("created", None)
                data = json.dumps(meta, sort_keys=True).encode()
            files[str(path.relative_to(root))] = data
    return files


def running_tasks() -> list[int]:
    """Process ids of Ray workers running one of our jobs now (Ray titles them ray::<task>)."""
    pids = []
    for entry in os.listdir("/proc"):
        try:
            title = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")[0]
        except (OSError, ValueError):
            continue
        if title == b"ray::_call":
            pids.append(int(entry))
    return pids


# -- settings and the local pool -------------------------------------------------------


def test_executor_checks_its_settings():
    assert Executor() == Executor("local", None, 3)
    Executor("ray", "auto"), Executor("ray", "ray://head.example:10001"), Executor("ray", "10.0.0.1:6379")
    with pytest.raises(ValueError, match="'dask': expected one of local, ray"):
        Executor("dask")
    with pytest.raises(ValueError, match="is for the ray executor"):
        Executor("local", "auto")
    with pytest.raises(ValueError, match="expected auto, ray://host:port"):
        Executor("ray", "head-node")
    with pytest.raises(ValueError, match="retries=-1"):
        Executor("ray", retries=-1)


def test_a_local_worker_runs_the_stage_step_itself():
    results = sorted(run_jobs(jf.square, list(range(6)), workers=2, progress=False, stage=jf.stage_with_pid))
    assert [(k, v) for k, v, _ in results] == [(k, k * k) for k in range(6)]
    assert os.getpid() not in {pid for _, _, pid in results}  # staged where it ran: in the workers


def test_a_process_that_has_used_ray_starts_clean_local_workers(monkeypatch):
    """Forking a driver whose Ray threads hold locks can hang a worker: such a driver's pool
    starts its workers from a fork server instead (and still gives the same results)."""
    monkeypatch.delitem(sys.modules, "ray", raising=False)
    assert jobs._pool_context().get_start_method() == "fork"
    monkeypatch.setitem(sys.modules, "ray", object())
    assert jobs._pool_context().get_start_method() == "forkserver"
    assert sorted(run_jobs(jf.square, list(range(4)), workers=2, progress=False)) == [0, 1, 4, 9]


def test_without_ray_the_ray_executor_is_one_line_saying_what_to_install(tmp_path, monkeypatch):
    code = (
        "import sys; sys.modules['ray'] = None\n"  # as if Ray were not installed
        "from dcbf_zoo.cli import main\n"
        f"sys.exit(main(['collect', '--out', {str(tmp_path / 'ds')!r}, '--episodes', '2', '--executor', 'ray', '--quiet']))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip() == 'dcbf collect: error: the ray executor needs Ray, which is not installed: pip install "dcbf_zoo[ray]"'
    assert not (tmp_path / "ds").exists()  # refused before any work
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ExecutorError, match="not installed"):  # the API refuses the same way
        list(run_jobs(jf.square, [1, 2], executor=RAY, progress=False))


def test_the_local_executor_never_imports_ray():
    code = (
        "import sys; from dcbf_zoo.jobs import run_jobs; import job_functions as jf\n"
        "assert sorted(run_jobs(jf.square, [1, 2, 3], workers=2, progress=False)) == [1, 4, 9]\n"
        "print('ray' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO / "tests")}
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout.strip() == "False"


def test_ray_is_an_optional_extra_that_make_setup_installs():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert any(d.startswith("ray") for d in project["optional-dependencies"]["ray"])
    assert not any(d.startswith("ray") for d in project["dependencies"])
    extras = re.search(r'-e "\.\[([^\]]*)\]"', (REPO / "Makefile").read_text())
    assert extras and "ray" in extras.group(1).split(","), "make setup installs the ray extra"


# -- Ray: same seeds, same bytes --------------------------------------------------------


@needs_ray
def test_ray_results_come_back_and_the_driver_stages_them(ray_instance):
    results = sorted(run_jobs(jf.square, list(range(6)), workers=2, progress=False, executor=RAY, stage=jf.stage_with_pid))
    assert [(k, v) for k, v, _ in results] == [(k, k * k) for k in range(6)]
    assert {pid for _, _, pid in results} == {os.getpid()}  # staged by the driver, not on a worker's disk
    with pytest.raises(ValueError, match="job 3: refused"):  # a job's own error, as itself (never retried)
        list(run_jobs(jf.refuse_three, list(range(6)), workers=2, progress=False, executor=RAY))


@needs_ray
def test_ray_workers_start_with_the_drivers_modules_as_forked_workers_do(ray_instance):
    wanted = ("dcbf_zoo.data.collect", "dcbf_zoo.evaluation.benchmark", "mujoco")
    assert all(name in sys.modules for name in wanted)  # this module imported them before the instance started
    assert list(run_jobs(jf.loaded, [wanted] * 2, workers=2, progress=False, executor=RAY)) == [sorted(wanted)] * 2


@needs_ray
def test_collection_through_ray_writes_the_same_part_as_the_local_pool(ray_instance, tmp_path):
    request = tiny_request(episodes=6, seed=2)
    local = collect(tmp_path / "local" / "ds", request, workers=2, progress=False)
    ray = collect(tmp_path / "ray" / "ds", request, workers=2, progress=False, executor=RAY)
    assert local["counts"] == ray["counts"] and local["producer"] == ray["producer"]
    assert part_files(tmp_path / "ray" / "ds") == part_files(tmp_path / "local" / "ds")


@needs_ray
def test_a_benchmark_through_ray_writes_the_same_results_as_the_local_pool(ray_instance, tmp_path):
    config = BenchmarkConfig(methods=("do_nothing", "initial"), counts=(4,), episodes=3, oracle_episodes=0)
    run_benchmark(config, tmp_path / "local", workers=2, progress=False)
    run_benchmark(config, tmp_path / "ray", workers=2, progress=False, executor=RAY)

    def rows(folder: Path) -> list[str]:  # one JSON line per episode, in a fixed order, times left out
        lines = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
        return sorted(json.dumps({k: v for k, v in r.items() if k not in TIMING}) for r in lines)

    assert len(rows(tmp_path / "ray")) == 6
    assert rows(tmp_path / "ray") == rows(tmp_path / "local")


# -- Ray: faults ------------------------------------------------------------------------


@needs_ray
def test_a_job_whose_worker_is_killed_is_retried_once_and_counted_once(ray_instance, tmp_path):
    jobs = [(str(tmp_path), k) for k in range(5)]
    assert sorted(run_jobs(jf.die_once, jobs, workers=2, progress=False, executor=RAY)) == [0, 1, 2, 3, 4]
    assert (tmp_path / "died-1").exists()  # it did die
    with pytest.raises(ExecutorError, match=r"a Ray worker died running a job, which did not finish in 2 tries"):
        list(run_jobs(jf.die_always, jobs, workers=2, progress=False, executor=Executor("ray", retries=1)))
    assert len(list(tmp_path.glob("died-1-*"))) == 2  # the first try and one retry


def kill_a_running_worker(killed: list[int]):
    """on_episode: after the first staged episode, SIGKILL the Ray workers then running episodes.
    The driver has already submitted the next task, but its worker may take a moment to start
    it (and the other one may have just finished), so it waits up to 60 s for one to be running."""

    def on_episode(k: int) -> None:
        deadline = time.monotonic() + 60.0
        while not killed and time.monotonic() < deadline:
            for pid in running_tasks():
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            if not killed:
                time.sleep(0.01)

    return on_episode


@needs_ray
def test_a_ray_worker_killed_mid_collection_is_retried_and_the_part_is_unchanged(ray_instance, dense_local, tmp_path):
    (request, local), killed = dense_local, []
    collect(tmp_path / "ds", request, workers=2, progress=False, executor=RAY, on_episode=kill_a_running_worker(killed))
    assert killed, "no worker was running an episode when the first one finished"
    assert part_files(tmp_path / "ds") == local


@needs_ray
def test_a_ray_worker_lost_for_good_stops_the_run_and_resume_completes_it_without_duplicates(ray_instance, dense_local, tmp_path):
    (request, local), root, killed = dense_local, tmp_path / "ds", []
    no_retries = Executor("ray", retries=0)
    with pytest.raises(ExecutorError, match="did not finish in 1 tries"):
        collect(root, request, workers=2, progress=False, executor=no_retries, on_episode=kill_a_running_worker(killed))
    staged = sorted((root / STAGING_DIR).glob("*/episode_*.npz"))
    assert 1 <= len(staged) < request.episodes  # what finished is kept
    collect(root, request, workers=2, progress=False, executor=RAY, resume=True)
    assert not list((root / STAGING_DIR).glob("*/episode_*.npz"))
    assert open_dataset(root).part("base").read("episodes/seed").tolist() == [episode_seed(3, k) for k in range(6)]
    assert part_files(root) == local


@needs_ray
def test_the_collect_command_runs_on_its_own_local_ray_instance(tmp_path):
    args = ["--objects", "4", "--area", "0.4", "0.4", "--episodes", "3", "--workers", "2", "--seed", "1", "--quiet"]
    for executor in ("local", "ray"):  # the same command line, --out included (the part records it)
        (tmp_path / executor).mkdir()
        command = [sys.executable, "-m", "dcbf_zoo.cli", "collect", "--out", "ds", "--executor", executor, *args]
        result = subprocess.run(command, capture_output=True, text=True, timeout=180, cwd=tmp_path / executor)
        assert result.returncode == 0, result.stderr[-2000:]
        assert "wrote part base (base): 3 episodes" in result.stdout
    assert part_files(tmp_path / "ray" / "ds") == part_files(tmp_path / "local" / "ds")
    np.testing.assert_array_equal(
        open_dataset(tmp_path / "ray" / "ds").part("base").read("steps/sim_state"),
        open_dataset(tmp_path / "local" / "ds").part("base").read("steps/sim_state"),
    )


@needs_ray
def test_collect_joins_a_running_cluster_at_its_address(tmp_path):
    """The README's cluster commands on this machine: `ray start --head`, then the command with
    --address; the part is the local pool's."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bin_dir, env = Path(sys.executable).parent, {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    head = subprocess.Popen(
        [str(bin_dir / "ray"), "start", "--head", "--block", f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True,
    )
    args = ["collect", "--out", "ds", "--objects", "4", "--area", "0.4", "0.4", "--episodes", "4", "--workers", "2", "--seed", "1", "--quiet"]
    (tmp_path / "ray").mkdir(), (tmp_path / "local").mkdir()  # the same command line in both (the part records it)
    try:
        deadline = time.monotonic() + 90
        while True:  # until the head answers
            joined = subprocess.run(
                [str(bin_dir / "dcbf"), *args, "--executor", "ray", "--address", f"127.0.0.1:{port}"],
                capture_output=True, text=True, timeout=180, env=env, cwd=tmp_path / "ray",
            )
            if joined.returncode == 0 or "could not start Ray" not in joined.stderr or time.monotonic() > deadline:
                break
            time.sleep(1)
    finally:
        os.killpg(head.pid, signal.SIGKILL)  # the head's whole session: its GCS, raylet and their workers
        head.wait()
    assert joined.returncode == 0, joined.stderr[-2000:]
    assert subprocess.run([str(bin_dir / "dcbf"), *args], capture_output=True, cwd=tmp_path / "local").returncode == 0
    assert part_files(tmp_path / "ray" / "ds") == part_files(tmp_path / "local" / "ds")
