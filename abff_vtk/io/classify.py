"""The input classifier: what a path holds (points, an image, a volume, a folder of inputs).

One rule for every front door (``abff-vtk fit``/``extract``, ``abff-vtk batch``,
:func:`abff_vtk.extraction.contours_from_file`):

* a file whose name ends with one of :data:`IMAGE_SUFFIXES` is an ``"image"``;
* one of :data:`VOLUME_SUFFIXES` (``.vti``, ``.mha``, ``.mhd``, ``.nii``,
  ``.nii.gz``) is a ``"volume"``;
* ``.npy`` is decided by its header (:mod:`numpy.lib.format`, no data read): a
  3-D array is a ``[z, y, x]`` ``"volume"``, any other shape is ``"points"``
  (the points reader then refuses what is not ``(N, 2)``, naming the shape);
  a 2-D ``.npy`` is never read as an image, so that ``(N, 2)`` and ``(40, 40)``
  are not told apart by a guess;
* one of the other :data:`POINT_SUFFIXES` (``.csv``, ``.txt``, ``.xy``,
  ``.dat``) is ``"points"``;
* a folder is a ``"folder"`` of inputs when it holds at least one
  non-hidden file with one of those suffixes, else a ``"volume"`` (a DICOM
  series; whether it is one is the reader's verdict).

Only a ``.npy`` file is opened (for its header); other files are classified
by name, and their readers check that they exist and what they hold.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from ..errors import InputError
from ..files import check_input_file
from .images import IMAGE_SUFFIXES
from .volumes import VOLUME_SUFFIXES

__all__ = ["POINT_SUFFIXES", "INPUT_KINDS", "input_kind", "has_input_suffix", "npy_shape"]

POINT_SUFFIXES = (".csv", ".txt", ".xy", ".dat", ".npy")
"""File suffixes read as point lists (``.npy``: when it does not hold a 3-D array)."""

INPUT_KINDS = ("points", "image", "volume", "folder")
"""What :func:`input_kind` returns."""


def has_input_suffix(name: str | os.PathLike[str]) -> bool:
    """Whether a file name ends with a suffix of an image, a volume or a points file.

    By name only (nothing is opened): this is how a folder's inputs are picked.

    Examples
    --------
    >>> from abff_vtk.io import has_input_suffix
    >>> has_input_suffix("scan.NII.GZ"), has_input_suffix("ring.dat"), has_input_suffix("a.doc")
    (True, True, False)
    """
    lower = os.fsdecode(os.fspath(name)).lower()
    return lower.endswith((*IMAGE_SUFFIXES, *VOLUME_SUFFIXES, *POINT_SUFFIXES))


def npy_shape(path: str | os.PathLike[str]) -> tuple[int, ...]:
    """The shape of the array in a ``.npy`` file, from its header (memory-mapped, no data read).

    Raises
    ------
    InputError
        The file cannot be read as a ``.npy`` array (a damaged header, Python
        objects, a truncated file, an ``.npz`` archive).
    """
    name = os.fsdecode(os.fspath(path))
    try:
        array = np.load(name, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - a damaged header can raise almost anything
        raise InputError(f"cannot read {name!r} as a .npy array: {exc}") from exc
    if not isinstance(array, np.ndarray):
        raise InputError(f"{name!r} is not a .npy array (it looks like an .npz archive)")
    return tuple(int(v) for v in array.shape)


def archive_error(name: str, error: type[Exception] = InputError) -> Exception:
    """The refusal of an ``.npz`` archive (NumPy's several-array format): which file to save."""
    return error(
        f"{name!r} is an .npz archive of arrays: save the one you mean as .npy, an (N, 2) "
        "points array or a 3-D [z, y, x] volume"
    )


def unsupported_error(name: str, error: type[Exception] = InputError) -> Exception:
    """The refusal of a name with no supported suffix, listing those accepted."""
    return error(
        f"{name!r} is not a supported input: use images ({', '.join(IMAGE_SUFFIXES)}), "
        f"point files ({', '.join(POINT_SUFFIXES)}), volumes (.npy holding [z, y, x], "
        f"{', '.join(VOLUME_SUFFIXES)}, a DICOM folder) or folders"
    )


def input_kind(path: str | os.PathLike[str]) -> str:
    """What an input path holds: ``"points"``, ``"image"``, ``"volume"`` or ``"folder"``.

    Parameters
    ----------
    path : str or path-like
        A file or a folder (see the module notes for the rule).

    Returns
    -------
    str
        One of :data:`INPUT_KINDS`.

    Raises
    ------
    InputError
        A name with no supported suffix (the message lists those accepted); a
        ``.npy`` file that is missing, a FIFO or a device, or whose header
        cannot be read.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from abff_vtk.io import input_kind
    >>> folder = tempfile.mkdtemp()
    >>> np.save(os.path.join(folder, "ring.npy"), np.zeros((50, 2)))
    >>> np.save(os.path.join(folder, "ct.npy"), np.zeros((4, 8, 8)))
    >>> [input_kind(os.path.join(folder, n)) for n in ("ring.npy", "ct.npy", "a.png", "b.dat")]
    ['points', 'volume', 'image', 'points']
    >>> input_kind(folder), input_kind("scan.nii.gz")
    ('folder', 'volume')
    """
    name = os.fsdecode(os.fspath(path))
    if os.path.isdir(name):
        try:
            entries = os.listdir(name)
        except OSError:
            entries = []
        for entry in entries:
            if (
                not entry.startswith(".")
                and has_input_suffix(entry)
                and os.path.isfile(os.path.join(name, entry))
            ):
                return "folder"
        return "volume"
    lower = name.lower()
    if lower.endswith(IMAGE_SUFFIXES):
        return "image"
    if lower.endswith(VOLUME_SUFFIXES):
        return "volume"
    if lower.endswith(".npy"):
        check_input_file(name, error=InputError, what="input", max_bytes=sys.maxsize)
        return "volume" if len(npy_shape(name)) == 3 else "points"
    if lower.endswith(POINT_SUFFIXES):
        return "points"
    if lower.endswith(".npz"):
        raise archive_error(name)
    raise unsupported_error(name)
