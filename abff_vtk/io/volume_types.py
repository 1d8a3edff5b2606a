"""The 3-D volume types (Volume, VolumeSlice, VolumeHeader) and the refusals of a header."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import ImageFileError, InputError

__all__ = ["Volume", "VolumeSlice", "VolumeHeader"]


@dataclass(frozen=True, eq=False)
class Volume:
    """A 3-D scalar volume on a regular axis-aligned grid.

    Parameters
    ----------
    array : array_like
        ``[z, y, x]`` values (numpy order; x varies fastest, as in VTK).
        Stored read-only.  Every axis must have at least 2 samples.
    spacing : (float, float, float)
        ``(sx, sy, sz)``, world distance between samples along x, y, z.
    origin : (float, float, float)
        World position of sample ``[0, 0, 0]``.
    source : str
        Where the volume came from, for messages.

    Notes
    -----
    The world position of sample ``[k, j, i]`` is
    ``origin + spacing * (i, j, k)``; orientation matrices (NIfTI qform
    rotation, DICOM direction cosines, MetaImage TransformMatrix) are not
    applied.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.io import Volume
    >>> volume = Volume(np.zeros((4, 5, 6)), spacing=(1.0, 1.0, 2.5))
    >>> volume.shape, volume.spacing
    ((4, 5, 6), (1.0, 1.0, 2.5))
    """

    array: np.ndarray
    spacing: tuple[float, float, float] = (1.0, 1.0, 1.0)
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = "volume array"

    def __post_init__(self) -> None:
        array = np.array(self.array, copy=True)
        if array.ndim != 3:
            raise InputError(
                f"{self.source} must be a 3-D array [z, y, x], got shape {array.shape}: "
                "for a 2-D picture use extract_contours"
            )
        if min(array.shape) < 2:
            raise InputError(
                f"{self.source} has shape {array.shape} (z, y, x), which is not 3-D: every axis "
                "needs at least 2 samples; for a single slice use extract_contours"
            )
        if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
            raise InputError(f"{self.source} must hold numbers, got dtype {array.dtype}")
        array.setflags(write=False)
        spacing = np.array(self.spacing, dtype=float).ravel()
        origin = np.array(self.origin, dtype=float).ravel()
        if spacing.size != 3 or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
            raise InputError(f"volume spacing must be three positive numbers, got {self.spacing!r}")
        if origin.size != 3 or not np.all(np.isfinite(origin)):
            raise InputError(f"volume origin must be three finite numbers, got {self.origin!r}")
        object.__setattr__(self, "array", array)
        object.__setattr__(self, "spacing", tuple(float(v) for v in spacing))
        object.__setattr__(self, "origin", tuple(float(v) for v in origin))
        object.__setattr__(self, "source", str(self.source))

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(nz, ny, nx)``."""
        return self.array.shape  # type: ignore[return-value]


class VolumeSlice(NamedTuple):
    """One slice of a volume as a 2-D image, with its in-plane geometry.

    ``image`` rows and columns are the two remaining axes in x, y, z order:
    a z-slice has columns x and rows y, a y-slice columns x and rows z, an
    x-slice columns y and rows z.  ``pixel_spacing`` and ``origin`` are the
    matching ``(columns, rows)`` values.
    """

    image: np.ndarray
    pixel_spacing: tuple[float, float]
    origin: tuple[float, float]


class VolumeHeader(NamedTuple):
    """What a volume file's header says, read without its voxels.

    Attributes
    ----------
    shape : (int, int, int)
        ``(nz, ny, nx)`` of one frame, in :class:`Volume`'s ``[z, y, x]`` order
        (a file with fewer than three axes has 1 for the missing ones).
    frames : int
        Samples along a fourth axis (NIfTI time points, a 4-D MetaImage's last
        axis); 1 for a 3-D volume.
    components : int
        Values per voxel (1 for a scalar volume).
    format : str
        ``"NIfTI"``, ``"MetaImage"``, ``"VTK XML image"``, ``"DICOM"`` or ``"npy"``.
    """

    shape: tuple[int, int, int]
    frames: int = 1
    components: int = 1
    format: str = ""

    @property
    def voxels(self) -> int:
        """Values in one frame: ``nz * ny * nx * components``."""
        nz, ny, nx = self.shape
        return int(nz) * int(ny) * int(nx) * int(self.components)


def _not_scalar(name: str, components: int) -> ImageFileError:
    return ImageFileError(
        f"{name!r} has {components} values per voxel (a vector, colour or 4-D volume): only "
        "scalar 3-D volumes can be sliced"
    )


def _not_3d(name: str, dims: tuple[int, int, int]) -> ImageFileError:
    return ImageFileError(
        f"{name!r} is not a 3-D volume (dimensions x, y, z = {dims[0]}, {dims[1]}, {dims[2]}): "
        "volumes need at least 2 samples along each axis; read a 2-D picture as an image"
    )


def _many_frames(name: str, fmt: str, dims: tuple[int, int, int], frames: int) -> ImageFileError:
    if fmt == "NIfTI":
        how = (
            "save the frame you want as its own 3-D file (for example FSL's "
            "fslroi IN OUT K 1 for frame K, or in Python with nibabel: "
            "nib.save(nib.load(path).slicer[..., K], 'frameK.nii.gz'))"
        )
    else:
        how = (
            "save the frame you want as its own 3-D file (for example in Python with "
            "SimpleITK: sitk.WriteImage(sitk.ReadImage(path)[:, :, :, K], 'frameK.mha'))"
        )
    return ImageFileError(
        f"{name!r} is a 4-D {fmt} volume: {frames} frames (0..{frames - 1}) of x, y, z = "
        f"{dims[0]}, {dims[1]}, {dims[2]}; only 3-D volumes are read (a reader would silently "
        f"take frame 0): {how}"
    )


def _check_volume_header(name: str, header: VolumeHeader, limit: int) -> None:
    nz, ny, nx = header.shape
    if header.frames > 1:
        raise _many_frames(name, header.format, (nx, ny, nz), header.frames)
    if header.components > 1:
        raise _not_scalar(name, header.components)
    if header.voxels > limit:
        raise ImageFileError(
            f"{name!r} holds x, y, z = {nx} x {ny} x {nz} = {header.voxels:,} voxels (from its "
            f"header), more than the limit of {limit:,}: crop or downsample the volume, or "
            "raise max_voxels"
        )
    if min(header.shape) < 2:
        raise _not_3d(name, (nx, ny, nz))
