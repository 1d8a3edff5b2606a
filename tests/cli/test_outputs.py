"""The command line's outputs destroy nothing (issue 12, section 2, outside batch).

Every command checks all its destinations before any work and writes them all or
none; an error is ``abff-vtk: error: ...`` with exit status 1 and no traceback.
Real files in a temporary folder; the CLI runs in-process (``main`` returns the
exit status) except in the tests marked ``integration``.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import stat
import subprocess
import sys

import cv2
import numpy as np
import pytest

from abff_vtk import ImplicitBSpline, load_shape
from abff_vtk.cli import main
from abff_vtk.errors import InputError, OutputFileError

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
FAST = ("--size", "9")


def run(capsys, *argv):
    """Run the CLI in-process; return (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def refused(code, err, *words):
    assert code == 1, err
    assert err.startswith("abff-vtk: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err


def entries(folder) -> list[str]:
    return sorted(os.listdir(folder))


@pytest.fixture(scope="module")
def points_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("points") / "cncv1.csv"
    np.savetxt(path, load_shape("cncv1").points, delimiter=",", header="x,y", comments="")
    return path


@pytest.fixture
def points(tmp_path, points_file):
    """A private copy of the points file in ``tmp_path`` (tests may try to overwrite it)."""
    path = tmp_path / "in.csv"
    shutil.copyfile(points_file, path)
    return path


def _disc_png(path, size=(64, 64), discs=(((32, 32), 20),)):
    image = np.zeros(size, np.uint8)
    for centre, radius in discs:
        cv2.circle(image, centre, radius, 255, -1)
    assert cv2.imwrite(str(path), image)
    return path


@pytest.fixture
def disc(tmp_path):
    return _disc_png(tmp_path / "disc.png")


@pytest.fixture
def two_discs(tmp_path):
    return _disc_png(tmp_path / "two.png", (64, 128), (((30, 32), 20), ((95, 32), 18)))


# ------------------------------------------------------------ output = input
@pytest.mark.parametrize("alias", ["same name", "hard link", "symbolic link"])
def test_fit_refuses_to_write_over_its_input(tmp_path, points, capsys, alias):
    before = points.read_bytes()
    target = points
    if alias != "same name":
        target = tmp_path / "alias.csv"
        (os.link if alias == "hard link" else os.symlink)(points, target)
    code, _, err = run(capsys, "fit", points, "-o", target, *FAST)
    refused(code, err, "input")
    assert points.read_bytes() == before


@pytest.mark.parametrize("option", ["-o", "--png"])
def test_fit_of_an_image_refuses_to_write_over_it(tmp_path, disc, capsys, option):
    before = disc.read_bytes()
    argv = ["fit", disc, "-o", tmp_path / "c.json", "--png", tmp_path / "p.png", *FAST]
    argv[argv.index(option) + 1] = disc
    code, _, err = run(capsys, *argv)
    refused(code, err, "input", "disc.png")
    assert disc.read_bytes() == before
    assert entries(tmp_path) == ["disc.png"]  # and nothing else was written


def test_extract_refuses_to_write_over_its_input(disc, capsys):
    before = disc.read_bytes()
    code, _, err = run(capsys, "extract", disc, "-o", disc)
    refused(code, err, "input")
    assert disc.read_bytes() == before


def test_a_numbered_name_that_is_the_input_is_refused_before_fitting(tmp_path, capsys):
    # two contours -> t_0.png and t_1.png; the input is t_1.png
    source = _disc_png(tmp_path / "t_1.png", (64, 128), (((30, 32), 20), ((95, 32), 18)))
    before = source.read_bytes()
    code, _, err = run(capsys, "fit", source, "-o", tmp_path / "t.png", "--all-contours", *FAST)
    refused(code, err, "t_1.png", "input")
    assert source.read_bytes() == before
    assert entries(tmp_path) == ["t_1.png"]
    code, _, err = run(capsys, "extract", source, "-o", tmp_path / "t.png", "--all-contours")
    refused(code, err, "t_1.png", "input")
    assert source.read_bytes() == before and entries(tmp_path) == ["t_1.png"]


# ------------------------------------------------------------ not a regular file
@pytest.mark.parametrize("option", ["-o", "--png", "--vtk", "--vtp"])
def test_a_fifo_destination_is_refused_and_nothing_blocks(tmp_path, points, capsys, option):
    fifo = tmp_path / {"-o": "c.json", "--png": "c.png", "--vtk": "c.vti", "--vtp": "c.vtp"}[option]
    os.mkfifo(fifo)
    # hold the read end open (non-blocking): a wrong open for writing would then not
    # hang the test, and whatever it wrote would show up here
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        argv = ["fit", points, "-o", tmp_path / "other.json", *FAST]
        if option == "-o":
            argv[3] = fifo
        else:
            argv += [option, fifo]
        code, _, err = run(capsys, *argv)
        refused(code, err, "FIFO")
        try:
            assert os.read(reader, 1 << 16) == b""
        except BlockingIOError:
            pass  # empty, with a writer still attached: nothing was written either
    finally:
        os.close(reader)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(entries(tmp_path)) == sorted([fifo.name, "in.csv"])


def test_extract_and_shape_refuse_a_fifo(tmp_path, disc, capsys):
    fifo = tmp_path / "p.csv"
    os.mkfifo(fifo)
    code, _, err = run(capsys, "extract", disc, "-o", fifo)
    refused(code, err, "FIFO")
    code, _, err = run(capsys, "shape", "cncv1", "-o", fifo)
    refused(code, err, "FIFO")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_device_node_destination_is_refused(tmp_path, points, capsys):
    if not IS_ROOT:
        pytest.skip("making a device node needs root")
    node = tmp_path / "c.json"
    try:
        os.mknod(node, stat.S_IFCHR | 0o600, os.makedev(1, 3))
    except OSError as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    code, _, err = run(capsys, "fit", points, "-o", node, *FAST)
    refused(code, err, "character device")
    assert stat.S_ISCHR(os.stat(node).st_mode)
    assert os.stat(node).st_rdev == os.makedev(1, 3)


def test_a_socket_destination_is_refused(tmp_path, points, capsys):
    path = tmp_path / "s.json"
    if len(os.fsencode(str(path))) > 100:
        pytest.skip("temporary path too long for a socket")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        server.bind(str(path))
        code, _, err = run(capsys, "fit", points, "-o", path, *FAST)
        refused(code, err, "socket")
    finally:
        server.close()


def test_a_folder_destination_is_refused(tmp_path, points, capsys):
    (tmp_path / "d.json").mkdir()
    code, _, err = run(capsys, "fit", points, "-o", tmp_path / "d.json", *FAST)
    refused(code, err, "folder")


# ------------------------------------------------------------ folders
@pytest.mark.parametrize("option", ["-o", "--png", "--vtk", "--vtp"])
def test_a_missing_folder_is_made_when_the_file_is_written(tmp_path, points, capsys, option):
    name = {"-o": "c.json", "--png": "c.png", "--vtk": "c.vti", "--vtp": "c.vtp"}[option]
    argv = ["fit", points, "-o", tmp_path / "c.json", *FAST]
    target = tmp_path / "made" / "deeper" / name
    if option == "-o":
        argv[3] = target
    else:
        argv += [option, target]
    code, _, _ = run(capsys, *argv)
    assert code == 0 and target.is_file()
    # a run refused before any work (a bad option) makes no folder
    refused_argv = [*argv, "--order", "5"]
    refused_argv[refused_argv.index(target)] = tmp_path / "never" / name
    with pytest.raises(SystemExit):
        main([str(a) for a in refused_argv])
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize("option", ["-o", "--png"])
def test_a_file_in_place_of_the_folder_is_refused(tmp_path, points, capsys, option):
    argv = ["fit", points, "-o", tmp_path / "c.json", "--png", tmp_path / "c.png", *FAST]
    argv[argv.index(option) + 1] = points / ("c.json" if option == "-o" else "c.png")
    code, _, err = run(capsys, *argv)
    refused(code, err, "not a folder")
    assert entries(tmp_path) == ["in.csv"]


def test_extract_into_a_missing_folder_makes_it(tmp_path, disc, capsys):
    code, _, _ = run(capsys, "extract", disc, "-o", tmp_path / "made" / "p.csv")
    assert code == 0 and (tmp_path / "made" / "p.csv").is_file()
    # a file in the way of the folder is still refused, before any work
    (tmp_path / "in_the_way").write_text("x")
    code, _, err = run(capsys, "extract", disc, "-o", tmp_path / "in_the_way" / "sub" / "p.csv")
    refused(code, err, "not a folder")


@pytest.mark.skipif(IS_ROOT, reason="root ignores permissions")
def test_a_read_only_folder_is_refused(tmp_path, points, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        code, _, err = run(capsys, "fit", points, "-o", folder / "c.json", *FAST)
        refused(code, err, "not writable")
        assert entries(folder) == []
    finally:
        folder.chmod(0o755)


def test_a_read_only_file_system_is_refused(tmpfs, points, capsys):
    folder = tmpfs("64k", readonly=True)
    code, _, err = run(capsys, "fit", points, "-o", folder / "c.json", *FAST)
    refused(code, err, "c.json")


def test_a_full_disk_is_refused_before_fitting(tmpfs, points, capsys):
    folder = tmpfs("64k")
    code, _, err = run(capsys, "fit", points, "-o", folder / "c.json", *FAST)
    refused(code, err, "full")
    assert entries(folder) == []
    code, _, err = run(capsys, "demo", "-o", folder / "demo")
    refused(code, err, "full")
    assert entries(folder) == []


def test_a_disk_that_fills_up_leaves_no_file_at_all(tmpfs, points, capsys):
    # 2 MiB pass the check; the JSON and the picture fit, the 8 MB field does not:
    # nothing may be left, not even the JSON written before the field
    folder = tmpfs("2m")
    code, out, err = run(capsys, "fit", points, "-o", folder / "c.json", "--png", folder / "c.png",
                         "--vtk", folder / "c.vti", *FAST)  # fmt: skip
    refused(code, err, "c.vti", "full")
    assert "wrote" not in out
    assert entries(folder) == []


def test_a_failure_leaves_existing_outputs_as_they_were(tmp_path, points, capsys, monkeypatch):
    import abff_vtk.interop.vtk_files as vtk_files

    old = {name: f"old {name}" for name in ("c.json", "c.png")}
    for name, text in old.items():
        (tmp_path / name).write_text(text)

    def broken(curve, path, **_):
        raise OSError(errno.EIO, "Input/output error", path)

    monkeypatch.setattr(vtk_files, "write_vtp", broken)
    code, _, err = run(capsys, "fit", points, "-o", tmp_path / "c.json", "--png",
                       tmp_path / "c.png", "--vtp", tmp_path / "c.vtp", *FAST)  # fmt: skip
    refused(code, err, "c.vtp")
    assert ".tmp" not in err  # the destination is named, not the temporary
    for name, text in old.items():
        assert (tmp_path / name).read_text() == text
    assert entries(tmp_path) == ["c.json", "c.png", "in.csv"]


# ------------------------------------------------------------ outputs of one command
def test_two_outputs_with_one_name_are_refused(tmp_path, points, capsys):
    code, _, err = run(capsys, "fit", points, "-o", tmp_path / "c.png", "--png", tmp_path / "c.png",
                       *FAST)  # fmt: skip
    refused(code, err, "same file")
    assert entries(tmp_path) == ["in.csv"]


@pytest.mark.parametrize(
    "option, name, words",
    [("--png", "c.json", ("picture", ".json")), ("--vtk", "c.vtk", (".vti",)),
     ("--vtp", "c.vti", (".vtp",)), ("--png", "c", ("picture",))],
)  # fmt: skip
def test_a_wrong_suffix_is_refused_before_fitting(tmp_path, points, capsys, option, name, words):
    code, _, err = run(capsys, "fit", points, "-o", tmp_path / "ok.json", option, tmp_path / name,
                       *FAST)  # fmt: skip
    refused(code, err, *words)
    assert entries(tmp_path) == ["in.csv"]


# ------------------------------------------------------------ demo and shape
def test_demo_into_an_existing_file(tmp_path, capsys):
    existing = tmp_path / "notes.txt"
    existing.write_text("mine")
    code, _, err = run(capsys, "demo", "-o", existing)
    refused(code, err, "not a folder", "notes.txt")
    assert existing.read_text() == "mine"
    code, _, err = run(capsys, "demo", "-o", existing / "sub")
    refused(code, err, "not a folder")
    assert entries(tmp_path) == ["notes.txt"]


def test_demo_refuses_a_fifo_in_its_folder(tmp_path, capsys):
    os.mkfifo(tmp_path / "xinzang.png")
    code, _, err = run(capsys, "demo", "-o", tmp_path)
    refused(code, err, "FIFO")
    assert entries(tmp_path) == ["xinzang.png"]


def test_demo_makes_its_folder_and_lists_the_files(tmp_path, capsys):
    folder = tmp_path / "a" / "b"
    code, out, err = run(capsys, "demo", "-o", folder)
    assert code == 0, err
    written = [line[len("wrote ") :] for line in out.splitlines() if line.startswith("wrote ")]
    assert sorted(os.path.basename(w) for w in written) == ["xinzang.json", "xinzang.png"]
    assert all(os.path.isfile(w) for w in written)
    assert entries(folder) == ["xinzang.json", "xinzang.png"]


def test_shape_prints_what_it_wrote_and_needs_a_name_for_o(tmp_path, capsys):
    code, out, err = run(capsys, "shape", "cncv1", "-o", tmp_path / "s.csv")
    assert code == 0, err
    assert out.strip() == f"wrote {tmp_path / 's.csv'}"
    with pytest.raises(SystemExit) as info:
        main(["shape", "-o", str(tmp_path / "x.csv")])
    assert info.value.code == 2
    assert not (tmp_path / "x.csv").exists()


# ------------------------------------------------------------ what is printed
def test_fit_prints_every_file_written(tmp_path, points, capsys):
    names = {"-o": "c.json", "--png": "c.png", "--vtp": "c.vtp"}
    argv = ["fit", points, *FAST]
    for option, name in names.items():
        argv += [option, tmp_path / name]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    written = [line for line in out.splitlines() if line.startswith("wrote ")]
    assert written == [f"wrote {tmp_path / n}" for n in names.values()]
    assert entries(tmp_path) == ["c.json", "c.png", "c.vtp", "in.csv"]

    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    summary = json.loads(out)  # nothing but the JSON on stdout
    assert summary["output"] == str(tmp_path / "c.json")
    assert summary["outputs"] == [str(tmp_path / n) for n in names.values()]


def test_fit_of_several_contours_lists_the_numbered_files(tmp_path, two_discs, capsys):
    code, out, err = run(capsys, "fit", two_discs, "-o", tmp_path / "c.json", "--png",
                         tmp_path / "c.png", "--all-contours", "--json", *FAST)  # fmt: skip
    assert code == 0, err
    summaries = json.loads(out)
    assert [s["outputs"] for s in summaries] == [
        [str(tmp_path / "c_0.json"), str(tmp_path / "c_0.png")],
        [str(tmp_path / "c_1.json"), str(tmp_path / "c_1.png")],
    ]
    for s in summaries:
        for name in s["outputs"]:
            assert os.path.isfile(name)
    assert ImplicitBSpline.load(tmp_path / "c_1.json").shape == (9, 9)


def test_extract_prints_every_file_written(tmp_path, two_discs, capsys):
    code, out, err = run(capsys, "extract", two_discs, "-o", tmp_path / "p", "--all-contours")
    assert code == 0, err
    lines = [line for line in out.splitlines() if line.startswith("wrote ")]
    assert "2 outline(s) and 0 hole(s) kept" in out
    assert [line.split(":")[0] for line in lines] == [
        f"wrote {tmp_path / 'p_0.csv'}",
        f"wrote {tmp_path / 'p_1.csv'}",
    ]  # numbered names of a name without suffix get .csv, not .json
    assert (tmp_path / "p_0.csv").read_text().startswith("x,y\n")


# ------------------------------------------------------------ exit statuses
@pytest.mark.parametrize("command", ["fit", "extract", "eval"])
def test_the_same_exit_statuses_for_fit_extract_and_eval(tmp_path, command, capsys):
    missing = tmp_path / "missing.png"
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3, size=(9, 9),
                                          domain=(-1, 1, -1, 1))  # fmt: skip
    curve.save(tmp_path / "c.json")
    argv = {"fit": ["fit", missing, "-o", tmp_path / "o.json"],
            "extract": ["extract", missing, "-o", tmp_path / "o.csv"],
            "eval": ["eval", tmp_path / "c.json", missing]}[command]  # fmt: skip
    code, _, err = run(capsys, *argv)
    refused(code, err, "missing.png")
    with pytest.raises(SystemExit) as info:
        main([str(a) for a in argv] + ["--no-such-option"])
    assert info.value.code == 2


def test_an_operating_system_error_is_a_clear_error(tmp_path, points, capsys, monkeypatch):
    import abff_vtk.points

    def denied(path):
        raise PermissionError(errno.EACCES, "Permission denied", os.fspath(path))

    monkeypatch.setattr(abff_vtk.points, "load_points", denied)
    code, _, err = run(capsys, "fit", points, "-o", tmp_path / "c.json")
    refused(code, err, "Permission denied", "in.csv")
    assert not (tmp_path / "c.json").exists()


def test_a_bug_keeps_its_traceback(tmp_path, points, monkeypatch):
    import abff_vtk.points

    def bug(path):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(abff_vtk.points, "load_points", bug)
    with pytest.raises(ZeroDivisionError):
        main(["fit", str(points), "-o", str(tmp_path / "c.json")])


# ------------------------------------------------------------ writers
def test_vtk_writers_raise_output_file_errors(tmp_path):
    from abff_vtk.interop import write_vti, write_vtp

    curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    with pytest.raises(OutputFileError, match="does not exist") as info:
        write_vti(curve, tmp_path / "missing" / "f.vti", resolution=8)
    assert isinstance(info.value, FileNotFoundError)  # as before OutputFileError existed
    fifo = tmp_path / "c.vtp"
    os.mkfifo(fifo)
    with pytest.raises(OutputFileError, match="FIFO"):
        write_vtp(curve, fifo)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    out = write_vti(curve, tmp_path / "f.vti", resolution=8)
    assert out.is_file() and entries(tmp_path) == ["c.vtp", "f.vti"]


class _FailingWriter:
    """A stand-in VTK writer whose Write() leaves half a file and fails."""

    def __init__(self, code):
        self.code = code

    def SetFileName(self, name):
        self.name = name

    def SetInputData(self, data):
        pass

    def SetDataModeToAppended(self):
        pass

    def SetCompressorTypeToZLib(self):
        pass

    def Write(self):
        with open(self.name, "w") as stream:
            stream.write("<VTKFile")
        return 0

    def GetErrorCode(self):
        return self.code


@pytest.mark.parametrize("code, message", [(errno.ENOSPC, "disk is full"), (0, "VTK could not")])
def test_a_failed_vtk_write_leaves_nothing(tmp_path, code, message):
    from pathlib import Path

    from abff_vtk.interop.vtk_files import _write

    target = tmp_path / "f.vti"
    target.write_text("old")
    with pytest.raises(OutputFileError, match=message) as info:
        _write(_FailingWriter(code), None, Path(target))
    assert str(target) in str(info.value)
    assert target.read_text() == "old"
    assert entries(tmp_path) == ["f.vti"]


def test_a_vtk_write_to_a_full_disk(tmpfs):
    from abff_vtk.interop import write_vti

    folder = tmpfs("2m")
    curve = ImplicitBSpline.from_function(lambda x, y: x - y, order=3, size=(5, 5))
    with pytest.raises(OutputFileError, match="disk is full"):
        write_vti(curve, folder / "f.vti", resolution=1000)
    assert entries(folder) == []


def test_a_picture_with_an_unknown_suffix_is_refused_before_writing(tmp_path):
    from abff_vtk.interop import draw_fit, write_picture

    with pytest.raises(InputError, match="no writer"):
        write_picture(tmp_path / "p.xyz", np.zeros((4, 4), np.uint8))
    curve = ImplicitBSpline.from_function(lambda x, y: x**2 + y**2 - 0.25, order=3, size=(9, 9),
                                          domain=(-1, 1, -1, 1))  # fmt: skip
    with pytest.raises(InputError):
        draw_fit(curve, size=64, filename=tmp_path / "p.json")
    assert entries(tmp_path) == []


def test_a_picture_on_a_full_disk(tmpfs):
    from abff_vtk.interop import write_picture

    folder = tmpfs("2m")
    noise = np.random.default_rng(1).integers(0, 256, (1500, 1500, 3), dtype=np.uint8)
    with pytest.raises(OutputFileError, match="disk is full"):
        write_picture(folder / "p.png", noise)
    assert entries(folder) == []


# ------------------------------------------------------------ as a separate process
def _cli(*argv, timeout=120):
    code = "import sys; from abff_vtk.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


@pytest.mark.integration
def test_a_fifo_destination_does_not_block_the_process(tmp_path, points):
    fifo = tmp_path / "c.json"
    os.mkfifo(fifo)
    done = _cli("fit", points, "-o", fifo, *FAST, timeout=60)  # a hang fails here
    assert done.returncode == 1, done.stderr
    assert "FIFO" in done.stderr and "Traceback" not in done.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@pytest.mark.integration
def test_fit_over_its_input_in_a_process(tmp_path, points):
    before = points.read_bytes()
    done = _cli("fit", points, "-o", points, *FAST)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("abff-vtk: error: ")
    assert points.read_bytes() == before
    done = _cli("demo", "-o", points)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert points.read_bytes() == before
