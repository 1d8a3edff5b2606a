"""abff_vtk.files: destinations checked before any work, atomic writes that destroy nothing.

Real files in a temporary folder: FIFOs, device nodes (as root), sockets, links,
read-only folders and (as root) small tmpfs mounts for a full or read-only disk.
"""

from __future__ import annotations

import errno
import os
import socket
import stat

import pytest

from abff_vtk.errors import AbffError, OutputFileError
from abff_vtk.files import (
    MissingFolderError,
    atomic_path,
    check_output_file,
    check_output_folder,
    check_outputs,
)

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def leftovers(folder) -> list[str]:
    """Temporary files atomic_path left behind (their names start with a dot)."""
    return sorted(name for name in os.listdir(folder) if name.startswith("."))


# ------------------------------------------------------------ check_output_file
def test_a_new_file_in_a_writable_folder_is_fine(tmp_path):
    target = tmp_path / "c.json"
    assert check_output_file(target) == str(target)
    assert not target.exists()  # a check writes nothing


def test_an_existing_regular_file_may_be_replaced(tmp_path):
    target = tmp_path / "c.json"
    target.write_text("old")
    assert check_output_file(target, inputs=[tmp_path / "other.csv"]) == str(target)


@pytest.mark.parametrize("alias", ["same", "hard link", "symbolic link"])
def test_the_input_is_refused_under_any_name(tmp_path, alias):
    source = tmp_path / "in.csv"
    source.write_text("x,y\n0,0\n")
    target = {"same": source, "hard link": tmp_path / "hard.csv",
              "symbolic link": tmp_path / "soft.csv"}[alias]  # fmt: skip
    if alias == "hard link":
        os.link(source, target)
    elif alias == "symbolic link":
        os.symlink(source, target)
    with pytest.raises(OutputFileError, match="is the input file"):
        check_output_file(target, inputs=[source], what="curve JSON")
    assert source.read_text() == "x,y\n0,0\n"


def test_a_fifo_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputFileError, match="FIFO"):
        check_output_file(fifo)  # opening it for writing would block: it must not
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_a_socket_is_refused(tmp_path):
    path = tmp_path / "s"
    if len(os.fsencode(str(path))) > 100:
        pytest.skip("temporary path too long for a socket")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        server.bind(str(path))
        with pytest.raises(OutputFileError, match="socket"):
            check_output_file(path)
    finally:
        server.close()
    assert stat.S_ISSOCK(os.stat(path).st_mode)


def test_a_character_device_is_refused(tmp_path):
    if not IS_ROOT:
        pytest.skip("making a device node needs root")
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o600, os.makedev(1, 3))
    except OSError as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    with pytest.raises(OutputFileError, match="character device"):
        check_output_file(node)
    with pytest.raises(OutputFileError, match="character device"):
        with atomic_path(node) as tmp:
            open(tmp, "w").write("x")
    assert stat.S_ISCHR(os.stat(node).st_mode)
    assert leftovers(tmp_path) == []


def test_a_folder_is_refused(tmp_path):
    with pytest.raises(OutputFileError, match="a folder"):
        check_output_file(tmp_path)
    with pytest.raises(OutputFileError, match="names a folder"):
        check_output_file(f"{tmp_path / 'new'}{os.sep}")


def test_a_missing_folder_is_refused_and_is_also_a_file_not_found_error(tmp_path):
    with pytest.raises(MissingFolderError, match="does not exist") as info:
        check_output_file(tmp_path / "missing" / "c.json")
    assert isinstance(info.value, FileNotFoundError)
    assert isinstance(info.value, OutputFileError) and isinstance(info.value, AbffError)


def test_a_file_in_place_of_the_folder_is_refused(tmp_path):
    (tmp_path / "afile").write_text("")
    with pytest.raises(OutputFileError, match="not a folder"):
        check_output_file(tmp_path / "afile" / "c.json")
    with pytest.raises(OutputFileError, match="in the way"):
        check_output_file(tmp_path / "afile" / "sub" / "c.json")


@pytest.mark.parametrize("name", ["", "a\0b.json", 42])
def test_bad_names_are_refused(name):
    with pytest.raises(OutputFileError):
        check_output_file(name)


def test_bytes_names_work(tmp_path):
    assert check_output_file(os.fsencode(str(tmp_path / "c.json"))) == str(tmp_path / "c.json")


@pytest.mark.skipif(IS_ROOT, reason="root ignores permissions")
def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(OutputFileError, match="not writable"):
            check_output_file(folder / "c.json")
    finally:
        folder.chmod(0o755)


@pytest.mark.skipif(IS_ROOT, reason="root ignores permissions")
def test_a_write_protected_file_is_refused(tmp_path):
    target = tmp_path / "keep.json"
    target.write_text("mine")
    target.chmod(0o444)
    with pytest.raises(OutputFileError, match="write-protected"):
        check_output_file(target)
    assert target.read_text() == "mine"


def test_a_read_only_file_system_is_refused(tmpfs):
    folder = tmpfs("64k", readonly=True)
    with pytest.raises(OutputFileError, match="read-only|not writable"):
        check_output_file(folder / "c.json")


def test_a_full_disk_is_refused(tmpfs):
    folder = tmpfs("64k")
    with pytest.raises(OutputFileError, match="full"):
        check_output_file(folder / "c.json")
    with pytest.raises(OutputFileError, match="full"):
        check_output_folder(str(folder))


# ------------------------------------------------------------ check_outputs
def test_check_outputs_skips_none_and_returns_the_names(tmp_path):
    names = check_outputs([("curve", tmp_path / "c.json"), ("picture", None),
                           ("field", tmp_path / "c.vti")])  # fmt: skip
    assert names == [str(tmp_path / "c.json"), str(tmp_path / "c.vti")]


def test_two_outputs_naming_one_file_are_refused(tmp_path):
    with pytest.raises(OutputFileError, match="same file"):
        check_outputs([("curve", tmp_path / "c.json"), ("picture", tmp_path / "." / "c.json")])
    existing = tmp_path / "a.png"
    existing.write_text("")
    os.link(existing, tmp_path / "b.png")
    os.symlink(existing, tmp_path / "s.png")
    for other in ("b.png", "s.png"):
        with pytest.raises(OutputFileError, match="same file"):
            check_outputs([("picture", existing), ("other", tmp_path / other)])


def test_check_outputs_refuses_an_input(tmp_path):
    source = tmp_path / "in.png"
    source.write_bytes(b"\x89PNG")
    with pytest.raises(OutputFileError, match="input"):
        check_outputs([("curve", tmp_path / "c.json"), ("picture", source)], inputs=[source])


# ------------------------------------------------------------ atomic_path
def test_atomic_path_writes_and_keeps_the_suffix(tmp_path):
    target = tmp_path / "scan.nii.gz"
    with atomic_path(target) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path)
        assert tmp.endswith(".nii.gz") and os.path.basename(tmp).startswith(".")
        open(tmp, "w").write("new")
    assert target.read_text() == "new"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("failure", [ValueError, KeyboardInterrupt])
def test_atomic_path_leaves_the_destination_and_no_temporary_after_an_exception(tmp_path, failure):
    target = tmp_path / "c.json"
    target.write_text("old")
    with pytest.raises(failure):
        with atomic_path(target) as tmp:
            open(tmp, "w").write("half")
            raise failure("stop")
    assert target.read_text() == "old"
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "code, message",
    [(errno.ENOSPC, "disk is full"), (errno.EACCES, "not writable"), (errno.EROFS, "not writable")],
)
def test_atomic_path_turns_system_errors_into_output_file_errors(tmp_path, code, message):
    target = tmp_path / "c.json"
    with pytest.raises(OutputFileError, match=message) as info:
        with atomic_path(target) as tmp:
            raise OSError(code, os.strerror(code), tmp)
    assert str(target) in str(info.value)
    assert not target.exists()
    assert leftovers(tmp_path) == []


def test_atomic_path_on_a_really_full_disk(tmpfs):
    folder = tmpfs("64k")
    target = folder / "big.bin"
    with pytest.raises(OutputFileError, match="disk is full"):
        with atomic_path(target) as tmp:
            with open(tmp, "wb") as stream:
                stream.write(b"x" * (1 << 20))
    assert os.listdir(folder) == []


def test_atomic_path_lets_the_project_errors_through(tmp_path):
    from abff_vtk.errors import PointsFileError

    with pytest.raises(PointsFileError, match="mine"):
        with atomic_path(tmp_path / "c.csv"):
            raise PointsFileError("mine")
    assert leftovers(tmp_path) == []


def test_atomic_path_never_replaces_a_fifo(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputFileError, match="FIFO") as info:
        with atomic_path(fifo) as tmp:
            open(tmp, "w").write("x")
    assert "cannot write" not in str(info.value)  # one clear message, not wrapped twice
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert leftovers(tmp_path) == []


def test_atomic_path_in_a_missing_folder(tmp_path):
    with pytest.raises(MissingFolderError):
        with atomic_path(tmp_path / "missing" / "c.json"):
            pass


def test_atomic_path_replaces_a_dangling_link(tmp_path):
    link = tmp_path / "c.json"
    os.symlink(tmp_path / "nowhere", link)
    with atomic_path(link) as tmp:
        open(tmp, "w").write("new")
    assert not link.is_symlink() and link.read_text() == "new"


def test_atomic_path_keeps_the_permissions_of_a_replaced_file(tmp_path):
    target = tmp_path / "private.json"
    target.write_text("old")
    target.chmod(0o600)
    with atomic_path(target) as tmp:
        open(tmp, "w").write("new")
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o600
    fresh = tmp_path / "fresh.json"
    with atomic_path(fresh) as tmp:
        open(tmp, "w").write("new")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(os.stat(fresh).st_mode) == 0o666 & ~mask


def test_atomic_path_writes_a_name_at_the_length_limit(tmp_path):
    target = tmp_path / ("c" * 250 + ".json")
    with atomic_path(target) as tmp:
        open(tmp, "w").write("x")
    assert target.read_text() == "x"
    assert leftovers(tmp_path) == []


def test_atomic_path_nests(tmp_path):
    """A writer given a temporary may itself write atomically (the CLI stages its files)."""
    target = tmp_path / "c.json"
    with atomic_path(target) as outer:
        with atomic_path(outer) as inner:
            open(inner, "w").write("x")
        assert leftovers(tmp_path) == [os.path.basename(outer)]
    assert target.read_text() == "x"
    assert leftovers(tmp_path) == []
