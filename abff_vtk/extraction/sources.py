"""Contours from where pictures come from: a slice of a volume, an image or a volume file.

The picture is read (:mod:`abff_vtk.io`) within its pixel and voxel limits,
then handed to :func:`~abff_vtk.extraction.contours.extract_contours`.
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any

from numpy.typing import ArrayLike

from ..errors import ImageFileError, InputError
from ..files import check_input_file
from ..io.arguments import _file_name, _limit
from ..io.classify import archive_error, has_input_suffix, input_kind, unsupported_error
from ..io.images import MAX_PIXELS, read_image, too_many_pixels
from ..io.volume_types import _check_volume_header
from ..io.volumes import (
    MAX_VOXELS,
    Volume,
    _volume_kind,
    parse_slice,
    read_volume,
    read_volume_header,
    volume_slice,
)
from .contours import extract_contours
from .field import volume_side
from .results import ExtractionResult

__all__ = ["extract_slice_contours", "contours_from_file"]


def extract_slice_contours(
    volume: Volume | ArrayLike,
    axis: str,
    index: int,
    *,
    world: bool = True,
    **options: Any,
) -> ExtractionResult:
    """Extract contours from one slice of a volume (iso-level = ``level``).

    Parameters
    ----------
    volume : Volume or array_like
        The volume.
    axis, index
        The slice, as for :func:`volume_slice`.
    world : bool
        Return points in the volume's world coordinates (the default), or in
        the slice's pixel coordinates.
    **options
        Keyword options of :func:`extract_contours` (``level``, ``label``,
        ``contours``, ``num_points``, ...), except ``pixel_spacing`` and
        ``origin``, which come from the volume.

    Returns
    -------
    ExtractionResult
        With ``slice`` set to ``(axis, index)``.

    Notes
    -----
    Without a ``label``, the level and the foreground side are decided once
    for the whole volume (:func:`~abff_vtk.extraction.field.volume_side`:
    Otsu's threshold of the volume, the objects dark when most of its six faces
    lie above it), not from the slice: so every slice of a volume takes the
    same side, also one whose object touches the slice's border.

    Examples
    --------
    A ball of radius 3 (signed distance, level 0); its z-slice through the
    centre is a circle of radius 3 in world units:

    >>> import numpy as np
    >>> from abff_vtk.extraction import extract_slice_contours
    >>> from abff_vtk.io import Volume
    >>> z, y, x = np.mgrid[0:16, 0:16, 0:16] * 0.5
    >>> ball = 3.0 - np.sqrt((x - 4) ** 2 + (y - 4) ** 2 + (z - 4) ** 2)
    >>> volume = Volume(ball, spacing=(0.5, 0.5, 0.5))
    >>> (circle,) = extract_slice_contours(volume, "z", 8, level=0.0)
    >>> radius = np.hypot(*(circle.points - 4.0).T)
    >>> bool(np.all(np.abs(radius - 3.0) < 0.01))
    True
    """
    for key in ("pixel_spacing", "origin"):
        if key in options:
            raise InputError(f"{key} comes from the volume; do not pass it for a volume slice")
    vol = volume if isinstance(volume, Volume) else read_volume(volume)
    axis_name = str(axis).strip().lower()
    image, pixel_spacing, origin = volume_slice(vol, axis_name, index)
    source = options.pop("source", None) or f"{vol.source} slice {axis_name}:{int(index)}"
    if world:
        options.update(pixel_spacing=pixel_spacing, origin=origin)
    if options.get("label") is None and options.get("side") is None:
        # one level and one side for the whole volume, not one per slice
        options["side"] = volume_side(
            vol.array, level=options.pop("level", None), invert=options.pop("invert", None)
        )
    result = extract_contours(image, source=source, **options)
    return replace(result, slice=(axis_name, int(index)))


def contours_from_file(
    path: str | os.PathLike[str],
    *,
    slice: str | tuple[str, int] | None = None,
    max_pixels: int = MAX_PIXELS,
    max_voxels: int = MAX_VOXELS,
    **options: Any,
) -> ExtractionResult:
    """Extract contours from an image file or from one slice of a volume file.

    Parameters
    ----------
    path : str or path-like
        An image (see :data:`~abff_vtk.io.IMAGE_SUFFIXES`), a volume file (``.vti``,
        ``.mha``, ``.mhd``, ``.nii``, ``.nii.gz``, a ``.npy`` holding a 3-D
        ``[z, y, x]`` array, memory-mapped) or a folder of DICOM slices; a
        ``.npy`` is told apart by its header (:func:`abff_vtk.io.input_kind`).
        FIFOs, devices and files larger than
        :data:`abff_vtk.files.MAX_INPUT_BYTES` are refused before reading.
    slice : str or (str, int), optional
        For volumes, required: ``"AXIS:INDEX"`` such as ``"z:31"``.
    max_pixels : int
        Refuse pictures (images, or the chosen slice of a volume) of more
        pixels than this, from the header when it can be read without decoding
        (see :func:`~abff_vtk.io.image_header_shape`).  Default :data:`MAX_PIXELS`.
    max_voxels : int
        Refuse volumes of more voxels than this, from the header (see
        :func:`read_volume_header`).  Default :data:`MAX_VOXELS`.
    **options
        Keyword options of :func:`extract_contours`.  For volumes the points are
        in the volume's world coordinates and ``pixel_spacing``/``origin`` may
        not be given.

    Returns
    -------
    ExtractionResult

    Raises
    ------
    ImageFileError, ExtractionError, InputError
        Each naming the file and what to change.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.extraction import contours_from_file
    >>> image = np.zeros((40, 40), np.uint8)
    >>> _ = cv2.circle(image, (20, 20), 12, 255, -1, lineType=cv2.LINE_AA)
    >>> path = os.path.join(tempfile.mkdtemp(), "disc.png")
    >>> cv2.imwrite(path, image)
    True
    >>> result = contours_from_file(path, num_points=64)
    >>> len(result[0]), result.source == path
    (64, True)
    """
    pixel_limit = _limit(max_pixels, "max_pixels")
    voxel_limit = _limit(max_voxels, "max_voxels")
    name = _file_name(path, "input")
    check_input_file(name, error=ImageFileError, what="input file", allow_folder=True)
    kind = _volume_kind(name)
    if kind is None and name.lower().endswith(".npy"):
        if input_kind(name) != "volume":
            raise ImageFileError(
                f"{name!r} does not hold a 3-D [z, y, x] array, so it is read as points, not "
                "as a picture: fit it as an (N, 2) points file, or save a 3-D array to "
                "contour its slices"
            )
        kind = ".npy"
    options = dict(options)
    options.pop("source", None)
    if kind is not None:
        if slice is None:
            raise InputError(
                f"{name!r} is a volume: choose a slice with --slice AXIS:INDEX (e.g. z:0)"
            )
        for key in ("pixel_spacing", "origin"):
            if options.get(key) is not None:
                raise InputError(
                    f"volume {name!r} carries its own spacing and origin: drop --pixel-spacing "
                    "and --origin"
                )
            options.pop(key, None)
        axis, index = parse_slice(slice)
        if kind != "dicom":  # a DICOM folder's headers are read by read_volume
            header = read_volume_header(name)
            _check_volume_header(name, header, voxel_limit)
            _check_slice_pixels(name, header.shape, axis, pixel_limit, " (from its header)")
        volume = read_volume(name, max_voxels=voxel_limit)
        _check_slice_pixels(name, volume.shape, axis, pixel_limit, "")
        return extract_slice_contours(volume, axis, index, **options)
    if name.lower().endswith(".npz"):
        raise archive_error(name, ImageFileError)
    if slice is not None:
        raise InputError(
            f"{name!r} is read as a 2-D image, so --slice does not apply: drop it, or use a "
            "volume (.vti, .mha, .mhd, .nii, .nii.gz, a 3-D .npy, DICOM folder)"
        )
    if name.lower().endswith((".dcm", ".dicom")) and os.path.isfile(name):
        raise ImageFileError(
            f"{name!r} is a single DICOM file: pass the folder that holds the series, with "
            "--slice AXIS:INDEX"
        )
    if not has_input_suffix(name):
        raise unsupported_error(name, ImageFileError)
    image = read_image(name, max_pixels=pixel_limit)
    return extract_contours(image, source=name, **options)


def _check_slice_pixels(
    name: str, shape: tuple[int, ...], axis: str, limit: int, when: str
) -> None:
    nz, ny, nx = shape
    rows, cols = {"z": (ny, nx), "y": (nz, nx), "x": (nz, ny)}[axis]
    if rows * cols > limit:
        raise too_many_pixels(rows, cols, f"a {axis} slice of {name!r}", limit, when)
