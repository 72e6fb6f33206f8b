"""`dcbf explain` refuses what it cannot honestly do, in one line and before the episode runs:
recorded steps over the caps (read from the .npz headers, not the arrays), odd readings of
recorded arrays, a Rerun recording or a picture that could not be written; and the picture's
printed path is the file written (issue 35, rows 6, 13, 15, 16)."""

import time
import tracemalloc
import zipfile

import numpy as np
import pytest
from numpy.lib import format as npy

from dcbf_zoo.cli import main
from dcbf_zoo.evaluation.recorded_steps import MAX_BYTES, MAX_STEPS, RecordedSteps, RecordedStepsError, read_recorded, write_recorded

BARRIER = "bottles4-hold10-refined-s0.01"


def claimed_npz(path, arrays: dict, data: bool = True):
    """An .npz whose members' headers claim `arrays` ({name: (shape, dtype)}), each followed by
    its zeros streamed in (compressed: a few hundred kB for 10^8 bytes), or by nothing (`data=False`):
    a file that claims more than it holds, which only a reader that reads arrays can notice."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, (shape, dtype) in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                header = {"descr": npy.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": tuple(shape)}
                npy.write_array_header_2_0(member, header)
                left = int(np.prod(shape)) * np.dtype(dtype).itemsize if data else 0
                chunk = bytes(1 << 20)
                while left > 0:
                    member.write(chunk[: min(left, len(chunk))])
                    left -= len(chunk)
    return path


def good_steps(tmp_path, name="logged.npz", steps=12):
    """A robot driven straight at a bottle 12 cm ahead, logged."""
    robot = np.column_stack([np.arange(steps) * 0.01, np.zeros(steps)])
    objects = np.tile([[0.2, 0.0, 0.1, 0.0], [0.0, 0.4, 0.1, 0.0]], (steps, 1, 1))
    return write_recorded(tmp_path / name, RecordedSteps(robot=robot, nominal=np.tile([0.01, 0.0], (steps, 1)), objects=objects))


def refused_in_one_line(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


# -- row 6: caps on recorded steps, checked from the headers ---------------------------------


def test_the_caps_let_an_hour_at_1_khz_of_16_objects_through():
    assert MAX_STEPS >= 3600 * 1000
    assert MAX_STEPS * (2 + 2 + 1 + 16 * 4) * 8 <= MAX_BYTES  # robot, nominal, time and the objects, as float64


def test_steps_over_the_step_cap_are_refused_from_the_headers_before_any_array_is_read(tmp_path, capsys):
    # the file: zero steps and no objects, a few hundred kB on disk; one step over the cap
    path = claimed_npz(tmp_path / "long.npz", {
        "robot": ((MAX_STEPS + 1, 2), np.float64), "nominal": ((MAX_STEPS + 1, 2), np.float64), "objects": ((MAX_STEPS + 1, 0, 4), np.float64),
    })
    assert path.stat().st_size < 2_000_000
    tracemalloc.start()
    start = time.perf_counter()
    with pytest.raises(RecordedStepsError) as refused:
        read_recorded(path)
    took = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert took < 0.5 and peak < 5_000_000  # the 57.6 MB arrays were never read
    text = str(refused.value)
    assert str(path) in text and "robot" in text and f"{MAX_STEPS + 1} steps" in text and f"cap of {MAX_STEPS} steps" in text
    err = refused_in_one_line(capsys, ["explain", "--steps", str(path), "--barrier", BARRIER, "--out", str(tmp_path / "long.png")])
    assert str(path) in err and "cap" in err and not (tmp_path / "long.png").exists()


def test_arrays_over_the_memory_cap_are_refused_from_the_headers_without_their_data(tmp_path):
    # a header claiming 16 GB of objects with no data behind it: a reader of arrays would fail otherwise
    path = claimed_npz(tmp_path / "wide.npz", {
        "robot": ((1000, 2), np.float64), "nominal": ((1000, 2), np.float64), "objects": ((1000, 500_000, 4), np.float64),
    }, data=False)
    with pytest.raises(RecordedStepsError) as refused:
        read_recorded(path)
    text = str(refused.value)
    assert str(path) in text and "objects" in text and "16.0 GB" in text and f"cap of {MAX_BYTES / 1e9:.1f} GB" in text


def test_small_stored_numbers_count_at_the_size_they_are_read_at(tmp_path):
    # int8 objects: 1 GB on disk, 8 GB once read as float64
    path = claimed_npz(tmp_path / "int8.npz", {
        "robot": ((1000, 2), np.float64), "nominal": ((1000, 2), np.float64), "objects": ((1000, 250_000, 4), np.int8),
    }, data=False)
    with pytest.raises(RecordedStepsError, match=r"objects.*8\.0 GB"):
        read_recorded(path)


def test_a_csv_over_the_step_cap_is_refused_from_its_line_count_before_its_rows_are_parsed(tmp_path):
    path = tmp_path / "long.csv"
    with open(path, "wb") as out:
        out.write(b"robot_x,robot_y,nominal_x,nominal_y\n")
        for _ in range((MAX_STEPS + 1) // 100_000 + 1):
            out.write(b"0,0,0,0\n" * 100_000)
    start = time.perf_counter()
    with pytest.raises(RecordedStepsError) as refused:
        read_recorded(path)
    assert time.perf_counter() - start < 0.5  # parsing every row takes ten seconds and more
    text = str(refused.value)
    assert str(path) in text and f"cap of {MAX_STEPS} steps" in text


def test_a_member_that_is_not_an_array_is_refused_by_name(tmp_path):
    path = tmp_path / "foreign.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("robot.npy", b"not an array at all")
    with pytest.raises(RecordedStepsError, match=r"foreign\.npz.*robot"):
        read_recorded(path)


# -- row 13: odd readings of recorded arrays ---------------------------------------------------


def steps_npz(tmp_path, **changes):
    arrays = {"robot": np.zeros((3, 2)), "nominal": np.zeros((3, 2)), "objects": np.zeros((3, 1, 4))}
    arrays.update(changes)
    path = tmp_path / "odd.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("changes, array, expected", [
    ({"control_period": np.array([0.04, 0.04, 1.0])}, "control_period", "one number"),
    ({"control_period": np.float64(0.0)}, "control_period", "positive"),
    ({"control_period": np.array("0.04")}, "control_period", "numbers"),
    ({"robot": np.zeros((3, 2)) + 1j}, "robot", "real numbers"),
    ({"robot": np.full((3, 2), "0.5")}, "robot", "numbers"),
    ({"objects": np.zeros((3, 1, 4), dtype=bool)}, "objects", "numbers"),
    ({"push_height": np.array([0.1])}, "push_height", "one number"),
], ids=["period-of-three", "period-zero", "period-string", "complex-robot", "string-robot", "bool-objects", "push-height-array"])
def test_odd_recorded_arrays_are_refused_naming_the_file_and_the_array(tmp_path, capsys, changes, array, expected):
    path = steps_npz(tmp_path, **changes)
    with pytest.raises(RecordedStepsError) as refused:
        read_recorded(path)
    text = str(refused.value)
    assert text.startswith(f"{path}: {array}") and expected in text
    err = refused_in_one_line(capsys, ["explain", "--steps", str(path), "--barrier", BARRIER, "--out", str(tmp_path / "odd.png")])
    assert f"{path}: {array}" in err


def test_steps_made_in_python_refuse_complex_and_text_numbers_too():
    with pytest.raises(RecordedStepsError, match=r"robot holds complex"):
        RecordedSteps(robot=np.zeros((2, 2)) + 1j, nominal=np.zeros((2, 2)), objects=np.zeros((2, 1, 4)))
    with pytest.raises(RecordedStepsError, match=r"nominal holds text"):
        RecordedSteps(robot=np.zeros((2, 2)), nominal=[["0", "0"], ["0", "0"]], objects=np.zeros((2, 1, 4)))
    with pytest.raises(RecordedStepsError, match=r"control_period=True"):
        RecordedSteps(robot=np.zeros((2, 2)), nominal=np.zeros((2, 2)), objects=np.zeros((2, 1, 4)), control_period=True)


def test_a_recorded_control_period_is_read_as_stored(tmp_path):
    assert read_recorded(steps_npz(tmp_path, control_period=np.float64(0.002))).control_period == 0.002
    assert read_recorded(steps_npz(tmp_path)).control_period == 0.04  # absent: the default


# -- row 15: --rerun (and --out) checked before any step runs ----------------------------------


@pytest.mark.parametrize("option, where", [("--rerun", "/proc/nope.rrd"), ("--out", "/proc/nope.png")])
def test_an_output_that_cannot_be_written_is_refused_before_the_episode(tmp_path, capsys, option, where):
    steps = good_steps(tmp_path)
    argv = ["explain", "--steps", str(steps), "--barrier", BARRIER, "--out", str(tmp_path / "story.png"), option, where]
    start = time.perf_counter()
    err = refused_in_one_line(capsys, argv)
    assert time.perf_counter() - start < 5.0
    assert f"{option} {where}" in err and "cannot be written" in err and "RuntimeError" not in err
    assert not (tmp_path / "story.png").exists() or option == "--out"


def test_a_recording_path_that_is_a_folder_or_below_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "file").write_text("")
    steps = good_steps(tmp_path)
    for where, why in ((tmp_path / "folder.rrd", "is a folder"), (tmp_path / "file" / "x.rrd", "is a file, not a folder")):
        err = refused_in_one_line(capsys, ["explain", "--steps", str(steps), "--barrier", BARRIER, "--rerun", str(where)])
        assert f"--rerun {where}" in err and why in err


@pytest.mark.parametrize("good, bad", [("--rerun", "--out"), ("--out", "--rerun")])
def test_the_writability_probe_leaves_nothing_behind(tmp_path, capsys, good, bad):
    # the good output's folders do not exist yet: they could be made, and are not made by the probe
    steps = good_steps(tmp_path)
    paths = {"--rerun": (tmp_path / "new" / "e.rrd", "/proc/nope.rrd"), "--out": (tmp_path / "new" / "e.png", "/proc/nope.png")}
    argv = ["explain", "--steps", str(steps), "--barrier", BARRIER, good, str(paths[good][0]), bad, paths[bad][1]]
    assert f"{bad} {paths[bad][1]}" in refused_in_one_line(capsys, argv)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logged.npz"]


# -- row 16: the printed picture is the file written -------------------------------------------


@pytest.mark.parametrize("given, written", [("story", "story.png"), ("story.v2", "story.v2.png"), ("story.svg", "story.svg"), ("story.png", "story.png")])
def test_the_printed_picture_is_the_file_written(tmp_path, capsys, given, written):
    steps = good_steps(tmp_path)
    assert main(["explain", "--steps", str(steps), "--barrier", BARRIER, "--margin", "0.5", "--out", str(tmp_path / given)]) == 0
    printed = capsys.readouterr().out
    assert f"picture: {tmp_path / written}\n" in printed
    assert (tmp_path / written).stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"logged.npz", written})
