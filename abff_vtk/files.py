"""Files the toolkit reads and writes: bounded inputs, outputs that destroy nothing.

Every reader calls :func:`check_input_file` before it opens a file, and every
command checks all its destinations with :func:`check_outputs` before any work,
then writes each one through :func:`atomic_path`.  So:

* a FIFO, a device, a socket or a file larger than the limit is refused before a
  byte is read (nothing blocks, nothing reads ``/dev/zero`` until memory runs out);
* an output that is one of the inputs (the same file, whatever its name), that is
  not a regular file, or whose folder is missing, not a folder, read-only or full,
  is refused before the fit, with nothing written;
* a write that fails half-way (a full disk, Ctrl-C) leaves the destination as it
  was and no temporary file behind.
"""

from __future__ import annotations

import errno
import os
import pathlib
import stat
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

from .errors import AbffError, MissingFolderError, OutputFileError

__all__ = [
    "MAX_INPUT_BYTES",
    "MIN_FREE_BYTES",
    "atomic_path",
    "check_input_file",
    "check_output_file",
    "check_output_folder",
    "check_outputs",
]

#: Largest input file read by default (points, images, volumes, curves), in bytes.
MAX_INPUT_BYTES = 2 << 30
#: Free space a destination's file system must have before any work, in bytes.
MIN_FREE_BYTES = 1 << 20
#: Longest part of a destination's name kept in its temporary file's name, so that a
#: destination whose name is close to the file system's limit (255 bytes) can be written.
_TEMPORARY_STEM = 96


_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a folder"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _name(path: str | os.PathLike, error: type[AbffError]) -> str:
    try:
        name = os.fsdecode(os.fspath(path))
    except TypeError:
        raise error(
            f"a file path must be a string or path-like, got {type(path).__name__}"
        ) from None
    if "\0" in name:
        raise error(f"the file name {name!r} contains a NUL character")
    return name


def check_input_file(
    path: str | os.PathLike,
    *,
    error: type[AbffError],
    what: str = "input file",
    max_bytes: int = MAX_INPUT_BYTES,
    allow_folder: bool = False,
) -> os.stat_result:
    """Check that ``path`` is a readable regular file of at most ``max_bytes``.

    Links are followed, so a link to ``/dev/zero`` is refused as a device.

    Parameters
    ----------
    path : path-like
        The file to read.
    error : type
        The :class:`~abff_vtk.errors.AbffError` subclass to raise (for instance
        :class:`~abff_vtk.errors.PointsFileError`).
    what : str
        What the file is, for the message.
    max_bytes : int
        The size limit.
    allow_folder : bool
        Accept a folder (a DICOM series).

    Returns
    -------
    os.stat_result
        The file's status (after following links).

    Raises
    ------
    AbffError
        Of type ``error``: missing, not a regular file, unreadable or too large.

    Examples
    --------
    >>> from abff_vtk.errors import PointsFileError
    >>> try:
    ...     check_input_file("/dev/null", error=PointsFileError, what="points file")
    ... except PointsFileError as exc:
    ...     print(exc)
    points file '/dev/null' is a character device, not a regular file: pass a file
    """
    name = _name(path, error)
    try:
        info = os.stat(name)
    except FileNotFoundError:
        raise error(f"{what} {name!r} does not exist: check the path") from None
    except OSError as exc:
        raise error(f"cannot read {what} {name!r}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(info.st_mode) and allow_folder:
        return info
    if not stat.S_ISREG(info.st_mode):
        raise error(f"{what} {name!r} is {_kind(info.st_mode)}, not a regular file: pass a file")
    if info.st_size > max_bytes:
        raise error(
            f"{what} {name!r} has {info.st_size} bytes, more than the limit of {max_bytes}; "
            "pass a smaller file (or raise the limit where the API offers it)"
        )
    if not os.access(name, os.R_OK):
        raise error(f"cannot read {what} {name!r}: permission denied")
    return info


def _same_file(a: os.stat_result, b: os.stat_result) -> bool:
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def output_path(path, *, suffix: str, noun: str, argument: str = "path") -> pathlib.Path:
    """``path`` as a :class:`~pathlib.Path` ending in ``suffix``, checked for writing.

    ``noun`` names the file in messages (``"picture"``, ``"drawing"``);
    ``argument`` the parameter that gave ``path``.  Then
    :func:`check_output_file` (``what`` is ``"noun (suffix)"``).

    Raises
    ------
    InputError
        ``path`` is not path-like, or does not end in ``suffix`` (any case).
    OutputFileError
        As :func:`check_output_file`.

    Examples
    --------
    >>> output_path("fit.PNG", suffix=".png", noun="picture").name
    'fit.PNG'
    >>> output_path("fit.jpg", suffix=".png", noun="picture")
    Traceback (most recent call last):
    ...
    abff_vtk.errors.InputError: 'fit.jpg': the picture's file name must end in .png
    """
    from .errors import InputError

    try:
        out = pathlib.Path(os.fspath(path))
    except TypeError as exc:
        raise InputError(f"{argument} must be a file path, got {type(path).__name__}") from exc
    if out.suffix.lower() != suffix:
        raise InputError(f"{os.fspath(path)!r}: the {noun}'s file name must end in {suffix}")
    check_output_file(out, what=f"{noun} ({suffix})")
    return out


def check_output_file(
    path: str | os.PathLike,
    *,
    inputs: Iterable[str | os.PathLike] = (),
    what: str = "output",
    overwrite: bool = True,
    make_folders: bool = False,
) -> str:
    """Check, before any work, that ``path`` can be written without destroying anything.

    Parameters
    ----------
    path : path-like
        The destination.
    inputs : iterable of path-like
        Files (or folders) the command reads: the destination must be none of them.
    what : str
        What the output is, for the message (``"curve JSON"``, ``"--png"``).
    overwrite : bool
        Whether an existing regular file may be replaced.

    Returns
    -------
    str
        The destination as given.

    Raises
    ------
    OutputFileError
        The destination is an input, not a regular file, write-protected, exists
        when ``overwrite`` is false, or its folder is missing, not a folder, not
        writable or full (:class:`MissingFolderError` when it is missing).

    Examples
    --------
    >>> import os, tempfile
    >>> from abff_vtk.errors import OutputFileError
    >>> folder = tempfile.mkdtemp()
    >>> source = os.path.join(folder, "in.csv")
    >>> _ = open(source, "w").write("x,y\\n")
    >>> try:
    ...     check_output_file(source, inputs=[source], what="curve JSON")
    ... except OutputFileError as exc:
    ...     print(str(exc).split(";")[1].strip())
    writing it would destroy the input: choose another file name
    """
    name = _name(path, OutputFileError)
    if not name:
        raise OutputFileError(f"{what}: the file name is empty")
    if name.endswith((os.sep, os.altsep or os.sep)) or os.path.basename(name) in (".", ".."):
        raise OutputFileError(f"{what} {name!r} names a folder; give a file name")
    try:
        info = os.stat(name)
    except (FileNotFoundError, NotADirectoryError):  # the folder check says which
        info = None
    except OSError as exc:
        raise OutputFileError(f"cannot write {what} {name!r}: {exc.strerror or exc}") from None
    if info is not None:
        if not stat.S_ISREG(info.st_mode):
            raise OutputFileError(
                f"{what} {name!r} is {_kind(info.st_mode)}, not a regular file; "
                "choose another file name"
            )
        for source in inputs:
            try:
                source_info = os.stat(source)
            except (OSError, TypeError, ValueError):
                continue
            if _same_file(info, source_info):
                raise OutputFileError(
                    f"{what} {name!r} is the input file {os.fspath(source)!r}; "
                    "writing it would destroy the input: choose another file name"
                )
        if not overwrite:
            raise OutputFileError(f"{what} {name!r} exists already; choose another name")
        if not os.access(name, os.W_OK):
            raise OutputFileError(
                f"{what} {name!r} is write-protected; make it writable or choose another name"
            )
    folder = os.path.dirname(os.path.abspath(name))
    if make_folders:  # the writer makes the missing folders: check where it would make them
        while not os.path.lexists(folder) and os.path.dirname(folder) != folder:
            folder = os.path.dirname(folder)
    check_output_folder(folder, what=what, path=name)
    return name


def check_output_folder(folder: str, *, what: str = "output", path: str | None = None) -> None:
    """Check that ``folder`` exists, is a folder, is writable and has room.

    Raises
    ------
    OutputFileError
        It is missing, not a folder, read-only or (nearly) full.
    """
    target = repr(path) if path is not None else "files"
    try:
        info = os.stat(folder)
    except FileNotFoundError:
        raise MissingFolderError(
            f"cannot write {what} {target}: the folder {folder!r} does not exist; create it first"
        ) from None
    except NotADirectoryError:
        raise OutputFileError(
            f"cannot write {what} {target}: a file is in the way of the folder {folder!r}"
        ) from None
    except OSError as exc:
        raise OutputFileError(f"cannot write {what} {target}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(info.st_mode):
        raise OutputFileError(f"cannot write {what} {target}: {folder!r} is not a folder")
    try:
        vfs = os.statvfs(folder)
    except OSError:  # not every file system reports its space
        vfs = None
    if vfs is not None and vfs.f_flag & os.ST_RDONLY:
        raise OutputFileError(
            f"cannot write {what} {target}: {folder!r} is on a read-only file system"
        )
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputFileError(
            f"cannot write {what} {target}: the folder {folder!r} is not writable"
        )
    if vfs is not None and vfs.f_bavail * vfs.f_frsize < MIN_FREE_BYTES:
        raise OutputFileError(
            f"cannot write {what} {target}: the disk holding {folder!r} is full; free some space"
        )


def check_outputs(
    outputs: Iterable[tuple[str, str | os.PathLike | None]],
    *,
    inputs: Iterable[str | os.PathLike] = (),
    make_folders: bool = False,
) -> list[str]:
    """Check every destination of a command at once, before any work.

    Parameters
    ----------
    outputs : iterable of (what, path)
        Each destination with what it is (``("curve JSON", "c.json")``); a path of
        ``None`` is skipped.
    inputs : iterable of path-like
        The files the command reads.
    make_folders : bool
        The writer will make missing folders (the command line does): a missing
        folder is then checked at its nearest existing ancestor.

    Returns
    -------
    list of str
        The destinations checked.

    Raises
    ------
    OutputFileError
        One destination cannot be written safely, or two are the same file.
    """
    sources = list(inputs)
    seen: dict[object, str] = {}
    checked = []
    for what, path in outputs:
        if path is None:
            continue
        name = check_output_file(path, inputs=sources, what=what, make_folders=make_folders)
        keys = [os.path.realpath(name)]
        try:  # two names of one existing file (a hard link)
            info = os.stat(name)
            keys.append((info.st_dev, info.st_ino))
        except OSError:
            pass
        for key in keys:
            if key in seen:
                raise OutputFileError(
                    f"{what} and {seen[key]} are the same file {name!r}; give each its own name"
                )
        for key in keys:
            seen[key] = what
        checked.append(name)
    return checked


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path to write to; rename it to ``path`` on success.

    The temporary name keeps the destination's suffix (some writers, such as
    OpenCV's, choose the format from it).  On any exception the temporary file
    is removed and the destination is left untouched; an operating-system
    failure (a full disk, a read-only folder) becomes an :class:`OutputFileError`.
    A destination that is not a regular file (a device node, a FIFO) is never
    replaced.

    Examples
    --------
    >>> import os, tempfile
    >>> target = os.path.join(tempfile.mkdtemp(), "out.txt")
    >>> with atomic_path(target) as tmp:
    ...     _ = open(tmp, "w").write("done")
    >>> open(target).read()
    'done'
    """
    name = _name(path, OutputFileError)
    folder = os.path.dirname(os.path.abspath(name))
    base = os.path.basename(name)
    suffix = "".join(pathlib.PurePath(base).suffixes[-2:])[:_TEMPORARY_STEM]
    mode = None
    try:
        try:
            info = os.stat(name)
        except FileNotFoundError:  # no file yet, or a link to nothing (which is replaced)
            info = None
        if info is not None:
            if not stat.S_ISREG(info.st_mode):
                raise OutputFileError(
                    f"{name!r} is {_kind(info.st_mode)}, not a regular file; "
                    "choose another file name"
                )
            mode = stat.S_IMODE(info.st_mode)  # a replaced file keeps its permissions
        handle, temporary = tempfile.mkstemp(
            prefix=f".{base[:_TEMPORARY_STEM]}.", suffix=f".tmp{suffix}", dir=folder
        )
    except OSError as exc:
        if isinstance(exc, AbffError):
            raise
        raise _output_error(name, exc) from None
    os.close(handle)
    try:
        yield temporary
        if mode is None:
            # mkstemp creates the file private (0600): give it the usual permissions
            mask = os.umask(0)
            os.umask(mask)
            mode = 0o666 & ~mask
        os.chmod(temporary, mode)
        os.replace(temporary, name)
    except OSError as exc:
        if isinstance(exc, AbffError):
            raise
        raise _output_error(name, exc) from exc
    finally:
        try:
            if os.path.lexists(temporary):
                os.remove(temporary)
        except OSError:  # the folder went away or became read-only: nothing to undo
            pass


def _output_error(name: str, exc: OSError) -> OutputFileError:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return OutputFileError(f"cannot write {name!r}: the disk is full; free some space")
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return OutputFileError(f"cannot write {name!r}: the folder is not writable")
    if exc.errno == errno.ENOENT:
        return MissingFolderError(
            f"cannot write {name!r}: its folder does not exist; create it first"
        )
    if exc.errno in (errno.EISDIR, errno.ENOTDIR):
        return OutputFileError(f"cannot write {name!r}: a folder is in the way of the file name")
    return OutputFileError(f"cannot write {name!r}: {exc.strerror or exc}")
