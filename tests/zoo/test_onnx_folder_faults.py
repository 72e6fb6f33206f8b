"""An exported ONNX folder (`dcbf export-onnx`) as a user, an attacker or a crash leaves it (issue 35,
rows 1-3 and 14): a filter made on it takes the card's settings and envelope and the torch barrier's
moves; the loader refuses, in one `OnnxFolderError` line naming the file, any graph `export.json`
does not vouch for; and an export killed part way leaves the old folder or the new one, never a mix.

Real exports on disk, real onnxruntime: two barriers are exported once per module and each test
tampers with a copy."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("onnx", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')
pytest.importorskip("onnxruntime", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')
import onnx  # noqa: E402

import dcbf_zoo  # noqa: E402
from dcbf_zoo.barriers.modeling_onnx import FILES, MANIFEST, OnnxFolderError, load_onnx_barrier  # noqa: E402
from dcbf_zoo.cli import main  # noqa: E402
from dcbf_zoo.control import DoNothing  # noqa: E402
from dcbf_zoo.files import CRASH_ENV, file_sha256  # noqa: E402
from dcbf_zoo.runtime import SafetyFilter  # noqa: E402
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode  # noqa: E402
from dcbf_zoo.zoo import export_onnx as exporting  # noqa: E402

OLD, NEW = "recommended", "mixed-canonical-initial"
"""Two barriers of the same frame and features: their graphs take the same inputs, so only the export's
own record tells one from the other."""
SAMPLES = 32
NEAR_TIE = 1e-5
"""|ΔB_global| below which two moves are a near-tie the backends' float order may decide either way."""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{name: folder} of the two barriers, exported once for the module (tests copy them)."""
    root = tmp_path_factory.mktemp("exported")
    return {name: exporting.export_onnx(name, root / name, samples=SAMPLES).folder for name in (OLD, NEW)}


@pytest.fixture
def folder(exported, tmp_path):
    """A copy of the recommended barrier's export, this test's to tamper with."""
    return shutil.copytree(exported[OLD], tmp_path / "onnx")


def manifest(folder) -> dict:
    return json.loads((folder / MANIFEST).read_text())


def write_manifest(folder, values: dict) -> None:
    (folder / MANIFEST).write_text(json.dumps(values, indent=2))


def reseal(folder, name: str) -> None:
    """export.json's checksum of `name` rewritten to the file's: what an attacker who edits both leaves."""
    values = manifest(folder)
    values["files"][name]["sha256"] = file_sha256(folder / name)
    write_manifest(folder, values)


def refused(folder, *words: str) -> str:
    """The loader's one-line refusal, checked to name each of `words`."""
    with pytest.raises(OnnxFolderError) as caught:
        load_onnx_barrier(folder)
    line = str(caught.value)
    assert "\n" not in line and all(w in line for w in words), line
    return line


def exported_name(folder) -> str:
    """The barrier a folder loads as, its three graphs and export.json agreeing."""
    load_onnx_barrier(folder)
    names = {f: exporting.exported_metadata(folder / f)["name"] for f in FILES.values()}
    names[MANIFEST] = manifest(folder)["name"]
    assert len(set(names.values())) == 1, names
    return names[MANIFEST]


# -- 1: the card's settings and envelope travel with the folder ------------------------


@pytest.mark.parametrize("backend", ["torch", "onnxruntime"])
def test_a_filter_on_an_export_takes_the_cards_settings_and_envelope(exported, backend):
    torch_filter = SafetyFilter(dcbf_zoo.load_barrier(OLD), backend=backend)
    onnx_filter = SafetyFilter(load_onnx_barrier(exported[OLD]), backend=backend)
    assert onnx_filter.config.margin == 0.1
    assert onnx_filter.config == torch_filter.config  # margin, ties, fallback and the rest
    assert onnx_filter.envelope == torch_filter.envelope


@pytest.mark.parametrize("backend", ["torch", "onnxruntime"])
def test_a_filter_on_an_export_takes_the_torch_barriers_moves_on_an_episode(exported, backend):
    config = SceneConfig(n_objects=12, heading=(200.0, 200.0))
    spec, task = make_episode(config, 3)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    torch_filter, onnx_filter = SafetyFilter(dcbf_zoo.load_barrier(OLD)), SafetyFilter(load_onnx_barrier(exported[OLD]), backend=backend)
    nominal, refused_steps = DoNothing(), 0
    for _ in range(60):
        o = world.observation(task.goal)
        u_nom = nominal.act(o)
        step = dict(sizes=o["object_sizes"], push_height=o["push_height"])
        u, info = torch_filter.step(o["robot"], o["objects"], u_nom, **step)
        v, other = onnx_filter.step(o["robot"], o["objects"], u_nom, **step)
        if not np.allclose(u, v, atol=1e-12):  # only a near-tie, which float order decides
            assert abs(info["b_global"] - other["b_global"]) <= NEAR_TIE, (u, v, info["b_global"], other["b_global"])
        refused_steps += not info["nominal_kept"]
        world.step(u)
    assert refused_steps >= 3  # the margin was in play


def test_export_json_carries_the_settings_and_the_loader_checks_them_against_the_graphs(folder):
    card = dcbf_zoo.load_barrier(OLD).record
    values = manifest(folder)
    assert values["filter_defaults"] == card.filter_defaults and values["envelope"] == card.envelope
    values["filter_defaults"]["margin"] = 0.0  # a quieter filter, in the one file without a checksum
    write_manifest(folder, values)
    refused(folder, ".onnx", "filter_defaults", MANIFEST)


# -- 2: only the graphs export.json vouches for load -----------------------------------


@pytest.mark.parametrize("graph", ["score.onnx", "barrier.onnx", "encode.onnx"])
def test_another_barriers_graph_is_refused(folder, exported, graph):
    shutil.copyfile(exported[NEW] / graph, folder / graph)
    refused(folder, graph, "sha256")
    reseal(folder, graph)  # the checksum made to match: the graph's own record still names the other barrier
    refused(folder, graph, "mixed-canonical-initial", "mixed-canonical-refined")


@pytest.mark.parametrize("checksum", ["sha256:" + "0" * 64, "", None, "missing"])
def test_a_zeroed_or_missing_checksum_is_refused(folder, checksum):
    values = manifest(folder)
    if checksum == "missing":
        del values["files"]["encode.onnx"]
    else:
        for entry in values["files"].values():
            entry["sha256"] = checksum
    write_manifest(folder, values)
    refused(folder, "encode.onnx" if checksum == "missing" else "checksum", MANIFEST)


def test_a_folder_without_export_json_is_refused(folder):
    (folder / MANIFEST).unlink()
    refused(folder, MANIFEST)


def test_an_export_of_an_older_format_is_refused_with_what_to_do(folder):
    values = manifest(folder)
    del values["format_version"]  # as an export before its folder carried the card's settings
    write_manifest(folder, values)
    line = refused(folder, MANIFEST, "format_version None")
    assert line.endswith("export the barrier again")


def test_a_symlinked_graph_is_refused_even_with_the_right_bytes(folder, tmp_path):
    elsewhere = tmp_path / "elsewhere.onnx"
    shutil.move(folder / "score.onnx", elsewhere)
    os.symlink(elsewhere, folder / "score.onnx")
    refused(folder, "score.onnx", "link")


def test_a_symlinked_export_json_is_refused(folder, tmp_path):
    shutil.move(folder / MANIFEST, tmp_path / MANIFEST)
    os.symlink(tmp_path / MANIFEST, folder / MANIFEST)
    refused(folder, MANIFEST, "link")


def test_an_initializer_with_external_data_is_refused(folder):
    path = folder / "encode.onnx"
    model = onnx.load(str(path))
    tensor = model.graph.initializer[0]
    tensor.ClearField("raw_data")
    tensor.ClearField("float_data")
    tensor.data_location = onnx.TensorProto.EXTERNAL
    for key, value in {"location": "../../../../etc/passwd", "offset": "0", "length": "64"}.items():
        tensor.external_data.add(key=key, value=value)
    path.write_bytes(model.SerializeToString())
    reseal(folder, "encode.onnx")
    refused(folder, "encode.onnx", "external data")


# -- 14: graphs the library cannot read are refused in our words -----------------------


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage"])
def test_an_unreadable_graph_is_refused_in_one_line(folder, damage):
    path = folder / "score.onnx"
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "garbage": b"\xff" * 64}[damage])
    reseal(folder, "score.onnx")
    line = refused(folder, "score.onnx", "not a readable ONNX graph")
    assert "InvalidProtobuf" not in line and "DecodeError" not in line


def test_a_node_of_a_foreign_domain_is_refused(folder):
    path = folder / "barrier.onnx"
    model = onnx.load(str(path))
    model.graph.node[0].domain = "evil.custom"
    model.opset_import.add(domain="evil.custom", version=1)
    path.write_bytes(model.SerializeToString())
    reseal(folder, "barrier.onnx")
    refused(folder, "barrier.onnx", "evil.custom")


def test_a_graph_with_other_inputs_is_refused(folder, exported):
    """The score graph's bytes in the place of encode: sealed and of the same barrier, but not encode."""
    shutil.copyfile(folder / "score.onnx", folder / "encode.onnx")
    reseal(folder, "encode.onnx")
    refused(folder, "encode.onnx", "encode")


# -- 3: an export killed part way leaves the old folder or the new ---------------------


def export_process(out, crash_at: str | None = None) -> subprocess.Popen:
    """`dcbf export-onnx --barrier NEW --out out` in a process of its own, killed at `crash_at` when given."""
    env = {k: v for k, v in os.environ.items() if k != CRASH_ENV}
    if crash_at:
        env[CRASH_ENV] = crash_at
    code = f"from dcbf_zoo.cli import main; raise SystemExit(main(['export-onnx', '--barrier', {NEW!r}, '--out', {str(out)!r}, '--samples', '{SAMPLES}']))"
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("point, left", [("onnx-graph-staged", OLD), ("onnx-export-staged", OLD), ("onnx-export-swapped", NEW)])
def test_an_export_killed_part_way_leaves_one_barrier(folder, point, left):
    process = export_process(folder, crash_at=point)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 75, err[-2000:]
    assert exported_name(folder) == dcbf_zoo.load_barrier(left).record.name
    if point != "onnx-export-swapped":
        return
    again = export_process(folder)  # a rerun finishes it, and leaves nothing of the killed one beside it (here, the old folder)
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err[-2000:]
    assert exported_name(folder) == dcbf_zoo.load_barrier(NEW).record.name
    assert sorted(p.name for p in folder.parent.iterdir()) == ["onnx"]


def test_an_export_killed_as_its_first_graph_lands_leaves_one_barrier(folder):
    """A real kill -9, sent the moment any graph in the folder is replaced."""
    first = {f: (folder / f).stat().st_ino for f in FILES.values()}
    process = export_process(folder)
    deadline = time.monotonic() + 300
    while process.poll() is None and time.monotonic() < deadline:
        try:
            changed = any(os.stat(folder / f).st_ino != first[f] for f in FILES.values())
        except FileNotFoundError:
            changed = True
        if changed:
            process.send_signal(signal.SIGKILL)
            break
    process.communicate(timeout=60)
    assert process.returncode == -signal.SIGKILL, "the export finished before it was killed"
    assert exported_name(folder) in {dcbf_zoo.load_barrier(n).record.name for n in (OLD, NEW)}


def test_an_out_folder_holding_other_files_is_refused_and_left_as_it_was(tmp_path, capsys):
    """The export replaces `--out` whole: a folder of the user's own is not an export's to replace."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["export-onnx", "--barrier", NEW, "--out", str(out), "--samples", str(SAMPLES)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert "holds ['notes.txt'], which no export wrote" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"] and [p.name for p in out.iterdir()] == ["notes.txt"]
