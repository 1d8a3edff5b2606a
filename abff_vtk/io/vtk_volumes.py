"""Volume files read with VTK: VTK XML image, MetaImage, NIfTI files and DICOM folders.

VTK is imported inside the functions, on first use (it takes about a second).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import ImageFileError
from ..files import check_input_file
from .arguments import _fmt
from .volume_types import (
    Volume,
    VolumeHeader,
    _check_volume_header,
    _many_frames,
    _not_3d,
    _not_scalar,
)

logger = logging.getLogger(__name__)


class _VtkErrors:
    """Collects a VTK algorithm's error messages instead of printing them."""

    def __init__(self, algorithm: Any) -> None:
        from vtkmodules.util.misc import calldata_type
        from vtkmodules.util.vtkConstants import VTK_STRING

        self.messages: list[str] = []

        @calldata_type(VTK_STRING)
        def on_error(_obj: Any, _event: str, message: Any = None) -> None:
            self.messages.append(str(message).strip() if message else "VTK error")

        @calldata_type(VTK_STRING)
        def on_warning(_obj: Any, _event: str, message: Any = None) -> None:
            logger.debug("VTK warning: %s", message)

        self._callbacks = (on_error, on_warning)
        algorithm.AddObserver("ErrorEvent", on_error)
        algorithm.AddObserver("WarningEvent", on_warning)


def _image_data_to_array(data: Any, name: str, *, copy: bool = True) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    scalars = data.GetPointData().GetScalars()
    if scalars is None and data.GetPointData().GetNumberOfArrays() > 0:
        scalars = data.GetPointData().GetArray(0)
    if scalars is None:
        raise ImageFileError(f"{name!r} holds no point-data array to slice")
    if scalars.GetNumberOfComponents() != 1:
        raise _not_scalar(name, scalars.GetNumberOfComponents())
    nx, ny, nz = data.GetDimensions()
    array = vtk_to_numpy(scalars).reshape(nz, ny, nx)
    return array.copy() if copy else array


def _meta_fields(name: str) -> dict[str, str]:
    """The ``key = value`` lines of a MetaImage header, up to ``ElementDataFile``."""
    fields: dict[str, str] = {}
    with open(name, "rb") as stream:
        text = stream.read(65536)
    for raw in text.split(b"\n"):
        key, sep, value = raw.partition(b"=")
        if not sep:
            continue
        key_text = key.strip().decode("latin-1")
        fields[key_text] = value.strip().decode("latin-1")
        if key_text == "ElementDataFile":
            break
    return fields


def _check_meta_data_files(name: str, fields: Mapping[str, str]) -> None:
    """Check the separate data file of a ``.mhd`` header like any input file."""
    data = fields.get("ElementDataFile", "").strip()
    if not data or data.upper() in ("LOCAL", "LIST") or " " in data or "%" in data:
        return
    folder = os.path.dirname(name)
    path = data if os.path.isabs(data) or not folder else os.path.join(folder, data)
    check_input_file(path, error=ImageFileError, what="MetaImage data file")


def _vtk_reader(name: str, kind: str) -> tuple[Any, _VtkErrors, VolumeHeader]:
    """A VTK reader of ``name`` with its header read (``UpdateInformation``), no voxels."""
    from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkDataSetAttributes
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
    from vtkmodules.vtkIOImage import vtkMetaImageReader, vtkNIFTIImageReader
    from vtkmodules.vtkIOXML import vtkXMLImageDataReader

    frames = 1
    if kind in (".mha", ".mhd"):
        fields = _meta_fields(name)
        try:
            ndims = int(fields.get("NDims", "3"))
            sizes = [int(v) for v in fields.get("DimSize", "").split()]
        except ValueError:
            raise ImageFileError(
                f"{name!r} is not a MetaImage volume VTK can read: its NDims or DimSize is not "
                "a list of integers"
            ) from None
        if ndims > 3 and len(sizes) >= 4:
            frames = math.prod(sizes[3:])
            if frames > 1:
                raise _many_frames(name, "MetaImage", (sizes[0], sizes[1], sizes[2]), frames)
        _check_meta_data_files(name, fields)
    reader = {
        ".vti": vtkXMLImageDataReader,
        ".mha": vtkMetaImageReader,
        ".mhd": vtkMetaImageReader,
    }.get(kind, vtkNIFTIImageReader)()
    errors = _VtkErrors(reader)
    if not reader.CanReadFile(name):
        raise ImageFileError(
            f"{name!r} is not a {kind} volume VTK can read ({reader.GetClassName()}): "
            "check the file and its suffix"
        )
    errors.messages.clear()
    reader.SetFileName(name)
    reader.UpdateInformation()
    if errors.messages:
        raise ImageFileError(f"cannot read volume {name!r}: {'; '.join(errors.messages)}")
    information = reader.GetOutputInformation(0)
    extent = information.Get(vtkStreamingDemandDrivenPipeline.WHOLE_EXTENT())
    if extent is None:
        raise ImageFileError(f"cannot read volume {name!r}: its header gives no extent")
    nx, ny, nz = (int(extent[2 * i + 1]) - int(extent[2 * i]) + 1 for i in range(3))
    field = vtkDataObject.GetActiveFieldInformation(
        information, vtkDataObject.FIELD_ASSOCIATION_POINTS, vtkDataSetAttributes.SCALARS
    )
    components = 1
    if field is not None and field.Has(vtkDataObject.FIELD_NUMBER_OF_COMPONENTS()):
        components = int(field.Get(vtkDataObject.FIELD_NUMBER_OF_COMPONENTS()))
    elif hasattr(reader, "GetNumberOfScalarComponents"):
        components = int(reader.GetNumberOfScalarComponents())
    fmt = {".vti": "VTK XML image", ".mha": "MetaImage", ".mhd": "MetaImage"}.get(kind, "NIfTI")
    if fmt == "NIfTI":
        frames = max(1, int(reader.GetTimeDimension()))
    return reader, errors, VolumeHeader((nz, ny, nx), frames, max(components, 1), fmt)


def _dicom_information(name: str) -> list[tuple[str, tuple[int, int, int]]]:
    """``(path, (nx, ny, nz))`` of every file of a folder that VTK reads as DICOM."""
    from vtkmodules.vtkIOImage import vtkDICOMImageReader

    found = []
    for entry in sorted(os.listdir(name)):
        path = os.path.join(name, entry)
        if not os.path.isfile(path):
            continue
        check_input_file(path, error=ImageFileError, what="DICOM file")
        reader = vtkDICOMImageReader()
        errors = _VtkErrors(reader)
        if not reader.CanReadFile(path):
            continue
        errors.messages.clear()
        reader.SetFileName(path)
        reader.UpdateInformation()
        if errors.messages:
            raise ImageFileError(f"cannot read DICOM file {path!r}: {'; '.join(errors.messages)}")
        e = reader.GetDataExtent()
        found.append((path, (e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1)))
    if not found:
        raise ImageFileError(
            f"no DICOM image found in folder {name!r}: pass the folder that holds one "
            "series of DICOM slices"
        )
    return found


def _read_vtk_file(name: str, kind: str, limit: int) -> Volume:
    reader, errors, header = _vtk_reader(name, kind)
    _check_volume_header(name, header, limit)
    reader.Update()
    data = reader.GetOutput()
    if errors.messages or data is None or data.GetNumberOfPoints() == 0:
        detail = "; ".join(errors.messages) or "no data"
        raise ImageFileError(f"cannot read volume {name!r}: {detail}")
    dims = data.GetDimensions()
    if min(dims) < 2:
        raise _not_3d(name, dims)
    array = _image_data_to_array(data, name, copy=False)  # Volume copies it
    origin = np.array(data.GetOrigin(), dtype=float)
    if kind in (".nii", ".nii.gz"):
        # vtkNIFTIImageReader leaves the position in the qform/sform matrix.
        matrix = reader.GetQFormMatrix() or reader.GetSFormMatrix()
        if matrix is not None:
            m = np.array([[matrix.GetElement(r, c) for c in range(4)] for r in range(4)])
            if np.allclose(m[:3, :3], np.eye(3), atol=1e-6):
                origin = origin + m[:3, 3]
            else:
                logger.info(
                    "%s: NIfTI orientation matrix is not applied (axes taken as "
                    "aligned, origin left at the reader's output origin)",
                    name,
                )
    return Volume(array, spacing=data.GetSpacing(), origin=tuple(origin), source=repr(name))


def _read_dicom_folder(name: str, limit: int) -> Volume:
    from vtkmodules.vtkIOImage import vtkDICOMImageReader

    # Each file is read on its own: vtkDICOMImageReader's directory mode gives
    # neither the slice positions nor its slice order, and it leaves the origin
    # at zero.  Slices are then ordered by their position along the normal.
    # The headers are read first, so that too many voxels are refused unread.
    found = _dicom_information(name)
    total = sum(math.prod(dims) for _, dims in found)
    if total > limit:
        nx, ny, _ = found[0][1]
        raise ImageFileError(
            f"DICOM folder {name!r} holds {len(found)} slices of {nx} x {ny} = {total:,} voxels "
            f"(from their headers), more than the limit of {limit:,}: keep fewer slices, or "
            "raise max_voxels"
        )
    slices = []
    for path, _dims in found:
        reader = vtkDICOMImageReader()
        errors = _VtkErrors(reader)
        reader.SetFileName(path)
        reader.Update()
        data = reader.GetOutput()
        if errors.messages or data is None or data.GetNumberOfPoints() == 0:
            detail = "; ".join(errors.messages) or "no pixel data"
            raise ImageFileError(f"cannot read DICOM file {path!r}: {detail}")
        # VTK stores the bottom row first: flip back to the file's row order.
        image = _image_data_to_array(data, path)[:, ::-1, :]
        position = np.array(reader.GetImagePositionPatient()[:3], dtype=float)
        cosines = np.array(reader.GetImageOrientationPatient()[:6], dtype=float)
        slices.append((path, image, position, cosines, tuple(data.GetSpacing()[:2])))
    if not slices:
        raise ImageFileError(
            f"no DICOM image found in folder {name!r}: pass the folder that holds one "
            "series of DICOM slices"
        )
    first_path, first_image, _, cosines, pixel_spacing = slices[0]
    for path, image, _, other, spacing in slices[1:]:
        if (
            image.shape != first_image.shape
            or not np.allclose(other, cosines, atol=1e-4)
            or (not np.allclose(spacing, pixel_spacing, rtol=1e-4))
        ):
            raise ImageFileError(
                f"DICOM files {first_path!r} and {path!r} differ in size, orientation or pixel "
                f"spacing: keep one series per folder ({name!r})"
            )
    normal = np.cross(cosines[:3], cosines[3:])
    if np.linalg.norm(normal) < 0.5:
        normal = np.array([0.0, 0.0, 1.0])
    elif not np.allclose(cosines, [1, 0, 0, 0, 1, 0], atol=1e-6):
        logger.info("%s: DICOM direction cosines %s are not applied", name, cosines)
    along = np.array([item[2] @ normal for item in slices])
    order = np.argsort(along, kind="stable")
    steps = np.diff(along[order])
    if steps.size == 0 or np.any(steps <= 1e-6 * max(1.0, float(np.max(np.abs(along))))):
        if steps.size == 0:
            raise _not_3d(name, (first_image.shape[2], first_image.shape[1], 1))
        raise ImageFileError(
            f"DICOM folder {name!r} has several slices at the same position: keep one series "
            "per folder"
        )
    if np.max(np.abs(steps - steps.mean())) > 0.01 * steps.mean():
        raise ImageFileError(
            f"the slices in DICOM folder {name!r} are not equally spaced (steps "
            f"{_fmt(float(steps.min()))}..{_fmt(float(steps.max()))}): a volume needs a "
            "regular grid"
        )
    array = np.concatenate([slices[i][1] for i in order], axis=0)
    spacing = (pixel_spacing[0], pixel_spacing[1], float(steps.mean()))
    origin = tuple(slices[order[0]][2])
    return Volume(array, spacing=spacing, origin=origin, source=repr(name))
