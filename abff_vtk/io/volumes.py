"""3-D volumes: reading them and their headers (arrays, .npy, VTK files, DICOM), slicing them."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ImageFileError, InputError
from ..files import check_input_file
from .arguments import _file_name, _limit
from .volume_types import Volume, VolumeHeader, VolumeSlice, _check_volume_header
from .vtk_volumes import _dicom_information, _read_dicom_folder, _read_vtk_file, _vtk_reader

__all__ = [
    "VOLUME_SUFFIXES",
    "MAX_VOXELS",
    "Volume",
    "VolumeSlice",
    "VolumeHeader",
    "read_volume_header",
    "read_volume",
    "parse_slice",
    "volume_slice",
]


VOLUME_SUFFIXES = (".vti", ".mha", ".mhd", ".nii", ".nii.gz")
"""File suffixes read as 3-D volumes (with VTK); a folder is read as a DICOM series."""

MAX_VOXELS = 1 << 29
"""Largest volume (voxels x values per voxel) read by default: 536,870,912, for
example 1024 x 1024 x 512.  Checked from the file's header before any voxel is
read; raise it with the ``max_voxels`` keyword of :func:`read_volume` and
:func:`abff_vtk.extraction.contours_from_file`."""

_AXES = ("x", "y", "z")


def _volume_kind(name: str) -> str | None:
    lower = name.lower()
    if os.path.isdir(name):
        return "dicom"
    for suffix in VOLUME_SUFFIXES:
        if lower.endswith(suffix):
            return suffix
    return None


def _npy_volume_header(name: str, size: int) -> VolumeHeader:
    fmt = np.lib.format
    try:
        with open(name, "rb") as stream:
            version = fmt.read_magic(stream)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(stream)
            elif version == (2, 0):
                shape, fortran, dtype = fmt.read_array_header_2_0(stream)
            else:
                shape, fortran, dtype = fmt._read_array_header(stream, version)
            offset = stream.tell()
    except Exception as exc:  # noqa: BLE001 - a damaged header raises many kinds
        raise ImageFileError(f"cannot read {name!r} as a .npy array: {exc}") from None
    if dtype.hasobject:
        raise ImageFileError(
            f"{name!r} holds Python objects (dtype {dtype}), not numbers: save a numeric array"
        )
    if len(shape) != 3:
        raise ImageFileError(
            f"{name!r} holds an array of shape {tuple(shape)}, not a 3-D [z, y, x] volume"
        )
    needed = offset + math.prod(int(v) for v in shape) * dtype.itemsize
    if needed > size:
        raise ImageFileError(
            f"{name!r} is truncated: its header describes {shape} values of {dtype} "
            f"({needed:,} bytes), the file has {size:,}"
        )
    return VolumeHeader(tuple(int(v) for v in shape), 1, 1, "npy")  # type: ignore[arg-type]


def read_volume_header(path: str | os.PathLike[str]) -> VolumeHeader:
    """Shape, frames and values per voxel of a volume file, from its header only.

    Parameters
    ----------
    path : str or path-like
        A ``.vti``, ``.mha``/``.mhd``, ``.nii``/``.nii.gz`` or ``.npy`` file, or a
        folder of DICOM slices.  Checked first with
        :func:`abff_vtk.files.check_input_file` (a FIFO or a device is refused,
        never opened); the data file a ``.mhd`` header names is checked too.

    Returns
    -------
    VolumeHeader
        ``shape`` ``(nz, ny, nx)``, ``frames``, ``components``, ``format``.  No
        voxel is read, so this is cheap however large the volume claims to be
        (for a DICOM folder every file's header is read).

    Raises
    ------
    ImageFileError
        A missing, unreadable or damaged file; a ``.npy`` file that does not hold
        a 3-D numeric array or is shorter than its header says; a 4-D MetaImage.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from abff_vtk.io import read_volume_header
    >>> path = os.path.join(tempfile.mkdtemp(), "scan.npy")
    >>> np.save(path, np.zeros((4, 5, 6), np.int16))
    >>> header = read_volume_header(path)
    >>> header.shape, header.frames, header.voxels
    ((4, 5, 6), 1, 120)
    """
    name = _file_name(path, "volume")
    info = check_input_file(name, error=ImageFileError, what="volume file", allow_folder=True)
    if name.lower().endswith(".npy") and not os.path.isdir(name):
        return _npy_volume_header(name, info.st_size)
    kind = _volume_kind(name)
    if kind is None:
        raise ImageFileError(
            f"{name!r} is not a volume file: use .vti, .mha, .mhd, .nii, .nii.gz, .npy or a "
            "folder of DICOM slices"
        )
    if kind == "dicom":
        found = _dicom_information(name)
        nx, ny, _ = found[0][1]
        nz = sum(dims[2] for _, dims in found)
        return VolumeHeader((nz, ny, nx), 1, 1, "DICOM")
    return _vtk_reader(name, kind)[2]


def read_volume(
    source: ArrayLike | str | os.PathLike[str] | Volume,
    *,
    spacing: Sequence[float] | None = None,
    origin: Sequence[float] | None = None,
    max_voxels: int = MAX_VOXELS,
) -> Volume:
    """Read a 3-D volume from an array, a VTK-readable file or a DICOM folder.

    Parameters
    ----------
    source : array_like, path or Volume
        A ``[z, y, x]`` array; a ``.vti`` (``vtkXMLImageDataReader``),
        ``.mha``/``.mhd`` (``vtkMetaImageReader``) or ``.nii``/``.nii.gz``
        (``vtkNIFTIImageReader``) file; a ``.npy`` file holding a 3-D array
        (unit spacing, zero origin); or a folder of DICOM slices
        (``vtkDICOMImageReader``).
    spacing, origin : (float, float, float), optional
        Only for arrays: ``(sx, sy, sz)`` and ``(ox, oy, oz)``; files carry
        their own.
    max_voxels : int
        Files: refuse volumes of more voxels (times values per voxel) than
        this, from the header (see :func:`read_volume_header`) before any voxel
        is read.  Default :data:`MAX_VOXELS`.

    Returns
    -------
    Volume

    Notes
    -----
    NIfTI: the position VTK stores in the qform (else sform) matrix becomes the
    origin when that matrix has no rotation.  DICOM: every file of the folder
    that ``vtkDICOMImageReader`` can read is one slice; VTK's bottom-row-first
    flip is undone (row 0 is the file's top row), slices are ordered by
    increasing ImagePositionPatient along the slice normal and must be equally
    spaced, and the origin is the first slice's ImagePositionPatient.  One
    series per folder.  Orientation matrices are not applied (see
    :class:`Volume`).

    Raises
    ------
    ImageFileError
        A missing or unreadable file, a FIFO or a device, a folder without
        DICOM images, a file that is not a 3-D scalar volume (2-D, 4-D with
        several frames, several values per voxel), more than ``max_voxels``.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from vtkmodules.vtkCommonDataModel import vtkImageData
    >>> from vtkmodules.vtkIOXML import vtkXMLImageDataWriter
    >>> from vtkmodules.util.numpy_support import numpy_to_vtk
    >>> from abff_vtk.io import read_volume
    >>> data = vtkImageData()
    >>> data.SetDimensions(4, 3, 2)
    >>> data.SetSpacing(0.5, 0.5, 2.0)
    >>> _ = data.GetPointData().SetScalars(numpy_to_vtk(np.arange(24.0)))
    >>> path = os.path.join(tempfile.mkdtemp(), "tiny.vti")
    >>> writer = vtkXMLImageDataWriter()
    >>> writer.SetFileName(path)
    >>> writer.SetInputData(data)
    >>> writer.Write()
    1
    >>> volume = read_volume(path)
    >>> volume.shape, volume.spacing, float(volume.array[1, 2, 3])
    ((2, 3, 4), (0.5, 0.5, 2.0), 23.0)
    """
    if isinstance(source, Volume):
        if spacing is not None or origin is not None:
            raise InputError("a Volume already has its spacing and origin")
        return source
    if isinstance(source, (str, os.PathLike)):
        name = _file_name(source, "volume")
        limit = _limit(max_voxels, "max_voxels")
        if spacing is not None or origin is not None:
            raise InputError(
                f"volume file {name!r} carries its own spacing and origin: drop them "
                "(or load the array yourself and pass it with spacing and origin)"
            )
        info = check_input_file(name, error=ImageFileError, what="volume", allow_folder=True)
        if name.lower().endswith(".npy") and not os.path.isdir(name):
            header = _npy_volume_header(name, info.st_size)
            _check_volume_header(name, header, limit)
            try:
                array = np.load(name, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise ImageFileError(f"cannot read {name!r} as a .npy array: {exc}") from None
            return Volume(array, source=repr(name))
        kind = _volume_kind(name)
        if kind is None:
            raise ImageFileError(
                f"{name!r} is not a volume file: use .vti, .mha, .mhd, .nii, .nii.gz, .npy or a "
                "folder of DICOM slices"
            )
        if kind == "dicom":
            return _read_dicom_folder(name, limit)
        return _read_vtk_file(name, kind, limit)
    return Volume(
        np.asarray(source),
        spacing=(1.0, 1.0, 1.0) if spacing is None else tuple(spacing),
        origin=(0.0, 0.0, 0.0) if origin is None else tuple(origin),
    )


def parse_slice(spec: str | tuple[str, int]) -> tuple[str, int]:
    """Parse a slice specification ``"AXIS:INDEX"`` (or pass a tuple through).

    Examples
    --------
    >>> from abff_vtk.io import parse_slice
    >>> parse_slice("z:12"), parse_slice(("X", 3))
    (('z', 12), ('x', 3))
    """
    if isinstance(spec, str):
        axis, sep, index = spec.partition(":")
        if not sep:
            raise InputError(f"slice must be AXIS:INDEX such as z:12, got {spec!r}")
    else:
        try:
            axis, index = spec
        except (TypeError, ValueError):
            raise InputError(f"slice must be AXIS:INDEX such as z:12, got {spec!r}") from None
    axis = str(axis).strip().lower()
    if axis not in _AXES:
        raise InputError(f"slice axis must be x, y or z, got {axis!r} in {spec!r}")
    try:
        number = int(str(index).strip())
    except ValueError:
        raise InputError(f"slice index must be an integer, got {index!r} in {spec!r}") from None
    return axis, number


def volume_slice(volume: Volume | ArrayLike, axis: str, index: int) -> VolumeSlice:
    """Take one slice of a volume as a 2-D image with its pixel spacing and origin.

    Parameters
    ----------
    volume : Volume or array_like
        The volume (an array is read with unit spacing, zero origin).
    axis : {"x", "y", "z"}
        The axis the slice is perpendicular to.
    index : int
        Sample index along that axis, ``0 <= index < n``.

    Returns
    -------
    VolumeSlice
        ``(image, pixel_spacing, origin)``; see :class:`VolumeSlice` for which
        axes the image's columns and rows are.

    Raises
    ------
    InputError
        Unknown axis or an index out of range.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.io import Volume, volume_slice
    >>> volume = Volume(np.zeros((4, 5, 6)), spacing=(1, 2, 3), origin=(10, 20, 30))
    >>> image, spacing, origin = volume_slice(volume, "y", 2)
    >>> image.shape, spacing, origin
    ((4, 6), (1.0, 3.0), (10.0, 30.0))
    """
    vol = volume if isinstance(volume, Volume) else read_volume(volume)
    axis_name = str(axis).strip().lower()
    if axis_name not in _AXES:
        raise InputError(f"slice axis must be x, y or z, got {axis!r}")
    a = _AXES.index(axis_name)
    size = vol.shape[2 - a]
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise InputError(f"slice index must be an integer, got {index!r}")
    if not 0 <= int(index) < size:
        raise InputError(
            f"slice index {index} is out of range for axis {axis_name} of {vol.source}, which "
            f"has {size} samples (0..{size - 1}): choose e.g. --slice {axis_name}:{size // 2}"
        )
    i = int(index)
    sx, sy, sz = vol.spacing
    ox, oy, oz = vol.origin
    if axis_name == "z":
        return VolumeSlice(vol.array[i, :, :], (sx, sy), (ox, oy))
    if axis_name == "y":
        return VolumeSlice(vol.array[:, i, :], (sx, sz), (ox, oz))
    return VolumeSlice(vol.array[:, :, i], (sy, sz), (oy, oz))
