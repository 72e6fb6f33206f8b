"""The library's own C++ test (native/tests/native_test.cpp), run through ctest as a user of the
CMake build would: SHA-256 on the standard's vectors, an exported folder opened and a wrong checksum
refused, no allocation on a repeated call, and B equal to torch's on a probe written here."""

import os
import subprocess

import numpy as np
import pytest
import torch

import dcbf_zoo
from dcbf_zoo.zoo.export_onnx import export_onnx


def write_probe(path, barrier, m: int = 16, c: int = 9, seed: int = 0) -> None:
    """int32 M, T, G, C, then float32 history, geometry, reference, robot and torch's B (the C++ test's format)."""
    rng = np.random.default_rng(seed)
    t = barrier.config.history
    hist = np.cumsum(rng.normal(0, 0.004, (m, t, 4)), axis=1).astype(np.float32)
    hist[:, :, :2] -= hist[:, :1, :2]
    hist[:, :, 2] = np.abs(hist[:, :, 2]) + 0.1
    hist[:, :, 3] = np.abs(hist[:, :, 3]) * 10
    geometry = np.stack([rng.uniform(0.03, 0.06, m), rng.uniform(0.12, 0.3, m), rng.uniform(0.08, 0.12, m)], 1).astype(np.float32)
    reference = rng.uniform(-0.2, 0.2, (m, 2)).astype(np.float32)
    robot = (reference[:, None, :] + rng.uniform(-0.01, 0.01, (m, c, 2))).astype(np.float32)
    with torch.inference_mode():
        encoding = barrier.encode(torch.from_numpy(hist), torch.from_numpy(geometry), torch.from_numpy(reference))
        b = barrier.score(encoding, torch.from_numpy(robot)).numpy()
    with open(path, "wb") as out:
        out.write(np.array([m, t, 3, c], np.int32).tobytes())
        for a in (hist, geometry, reference, robot, b):
            out.write(np.ascontiguousarray(a, np.float32).tobytes())


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("ctest") / "exported"
    export_onnx("mixed-canonical-refined", out)
    return out


def test_ctest_passes_on_an_exported_folder(native_build, exported, tmp_path):
    out = exported
    write_probe(tmp_path / "probe.bin", dcbf_zoo.load_barrier("mixed-canonical-refined"))
    env = {**os.environ, "DCBF_TEST_EXPORT": str(out), "DCBF_TEST_PROBE": str(tmp_path / "probe.bin")}
    run = subprocess.run(["ctest", "--test-dir", str(native_build), "--output-on-failure"], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "100% tests passed" in run.stdout


def test_the_cpp_test_can_fail(native_build, exported, tmp_path):
    """A probe whose B are not the barrier's fails the C++ test: its comparison is live."""
    out = exported
    probe = tmp_path / "probe.bin"
    write_probe(probe, dcbf_zoo.load_barrier("mixed-canonical-refined"))
    data = bytearray(probe.read_bytes())
    data[-4:] = np.float32(5.0).tobytes()  # the last pair's B
    probe.write_bytes(bytes(data))
    run = subprocess.run([str(native_build / "dcbf_native_test"), str(out), str(probe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and "differs from torch's" in run.stderr


def test_the_1khz_replay_example_runs_a_recorded_steps_file(native_build, exported, tmp_path):
    """native/examples: an episode of the package's world written as a .csv steps file, replayed
    through the library at 1 kHz (not paced: the test measures nothing), its latency printed."""
    import sys

    sys.path.insert(0, str(native_build.parent / "examples"))
    from record_episode import record

    steps = tmp_path / "steps.csv"
    record(str(steps), objects=10, seed=1, steps=12, barrier="mixed-canonical-refined")
    run = subprocess.run([str(native_build / "replay_1khz"), str(exported), str(steps), "--no-pace"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert "calls at 1000 Hz" in run.stdout and "latency (ms): median" in run.stdout and "0 untrusted" in run.stdout
