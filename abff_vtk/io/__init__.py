"""File input and output: 2-D images, 3-D volumes and their slices, points CSV files.

Modules: :mod:`.images` (image files, read with OpenCV, and their headers),
:mod:`.volumes` (volumes from arrays, ``.npy`` and VTK-readable files or DICOM
folders; slices), :mod:`.volume_types` (:class:`Volume`, :class:`VolumeSlice`,
:class:`VolumeHeader`), :mod:`.vtk_volumes` (the VTK readers),
:mod:`.points_csv` (the ``x,y`` CSV writer), :mod:`.arguments` (the checks
every reader shares), :mod:`.classify` (:func:`input_kind`: what a path holds,
the one rule every front door uses).

Bounded inputs
--------------
Every file is checked with :func:`abff_vtk.files.check_input_file` before it is
opened (FIFOs, devices and oversized files are refused, nothing blocks).  The
size of a picture is read from its header (:func:`image_header_shape`,
:func:`read_volume_header`) and refused before decoding when it exceeds
:data:`MAX_PIXELS` pixels or :data:`MAX_VOXELS` voxels (``max_pixels`` and
``max_voxels`` raise them).  Files holding several images (multi-page TIFF,
animated PNG/WebP/GIF, 4-D NIfTI or MetaImage) are refused with the number of
pages or frames, never read from the first one silently.
"""

from .classify import INPUT_KINDS, POINT_SUFFIXES, has_input_suffix, input_kind, npy_shape
from .images import IMAGE_SUFFIXES, MAX_PIXELS, image_header_shape, read_image, too_many_pixels
from .points_csv import write_points_csv
from .volumes import (
    MAX_VOXELS,
    VOLUME_SUFFIXES,
    Volume,
    VolumeHeader,
    VolumeSlice,
    parse_slice,
    read_volume,
    read_volume_header,
    volume_slice,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_PIXELS",
    "image_header_shape",
    "too_many_pixels",
    "read_image",
    "VOLUME_SUFFIXES",
    "MAX_VOXELS",
    "Volume",
    "VolumeSlice",
    "VolumeHeader",
    "read_volume_header",
    "read_volume",
    "parse_slice",
    "volume_slice",
    "write_points_csv",
    "POINT_SUFFIXES",
    "INPUT_KINDS",
    "input_kind",
    "has_input_suffix",
    "npy_shape",
]
