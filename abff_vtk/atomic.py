"""Atomic file output: write beside the destination, then rename into place.

A reader (or a crash, or Ctrl-C) never leaves half a file behind: the data goes
to a temporary file in the destination's folder, which is moved over the
destination with :func:`os.replace` only once it is complete.
"""

from __future__ import annotations

import os
import pathlib
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["atomic_path"]


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path to write to; rename it to ``path`` on success.

    The temporary name keeps the destination's suffix (some writers, such as
    OpenCV's, choose the format from it).  On any exception the temporary file
    is removed and the destination is left untouched.

    Examples
    --------
    >>> import os, tempfile
    >>> target = os.path.join(tempfile.mkdtemp(), "out.txt")
    >>> with atomic_path(target) as tmp:
    ...     _ = open(tmp, "w").write("done")
    >>> open(target).read()
    'done'
    """
    name = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(name))
    base = os.path.basename(name)
    suffix = "".join(pathlib.PurePath(base).suffixes[-2:])
    handle, temporary = tempfile.mkstemp(prefix=f".{base}.", suffix=f".tmp{suffix}", dir=folder)
    os.close(handle)
    try:
        yield temporary
        # mkstemp creates the file private (0600): give it the usual permissions
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(temporary, 0o666 & ~mask)
        os.replace(temporary, name)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
