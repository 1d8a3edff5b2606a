"""Tests of abff_vtk.io.classify: one input classifier for fit, extract, batch and the API."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from abff_vtk.batch import plan_batch
from abff_vtk.errors import ImageFileError, InputError
from abff_vtk.extraction import contours_from_file, extract_slice_contours
from abff_vtk.io import (
    IMAGE_SUFFIXES,
    INPUT_KINDS,
    POINT_SUFFIXES,
    VOLUME_SUFFIXES,
    Volume,
    has_input_suffix,
    input_kind,
    npy_shape,
    read_volume,
)
from abff_vtk.points import load_points


def ring(n: int = 40, radius: float = 5.0) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[radius * np.cos(t) + 10, radius * np.sin(t) + 10]


def ball(slices: int = 4, side: int = 24) -> np.ndarray:
    z, y, x = np.mgrid[0:slices, 0:side, 0:side].astype(float)
    return (7.0 - np.hypot(x - 11.7, y - 11.2) - 0.2 * z).astype(np.float32)


def write_vti(path, array: np.ndarray) -> str:
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    data = vtkImageData()
    nz, ny, nx = array.shape
    data.SetDimensions(nx, ny, nz)
    data.GetPointData().SetScalars(numpy_to_vtk(np.ascontiguousarray(array).ravel()))
    writer = vtkXMLImageDataWriter()
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    assert writer.Write() == 1
    return str(path)


# ------------------------------------------------------------ point files
@pytest.mark.parametrize("suffix", [".csv", ".txt", ".dat", ".xy", ".CSV", ".Dat"])
def test_text_point_files_are_points_and_load(tmp_path, suffix):
    path = tmp_path / f"ring{suffix}"
    points = ring()
    header = "x,y\n" if suffix.lower() == ".csv" else ""
    sep = "," if suffix.lower() == ".csv" else " "
    path.write_text(header + "".join(f"{float(x)!r}{sep}{float(y)!r}\n" for x, y in points))
    assert input_kind(path) == "points"
    np.testing.assert_allclose(load_points(path), points)


def test_npy_points_by_their_header(tmp_path):
    np.save(tmp_path / "ring.npy", ring())
    assert input_kind(tmp_path / "ring.npy") == "points"
    assert npy_shape(tmp_path / "ring.npy") == (40, 2)


@pytest.mark.parametrize("shape", [(40, 3), (40, 40), (7,), (2, 2, 2, 2), ()])
def test_npy_of_any_other_shape_than_3d_is_points_and_the_reader_names_it(tmp_path, shape):
    """The batch's rule, kept: not 3-D means points; the points reader refuses non-(N, 2)."""
    path = tmp_path / "other.npy"
    np.save(path, np.zeros(shape))
    assert input_kind(path) == "points"
    with pytest.raises(Exception, match=r"\(N, 2\)"):
        load_points(path)


def test_npy_3d_is_a_volume(tmp_path):
    np.save(tmp_path / "ct.npy", ball())
    assert input_kind(tmp_path / "ct.npy") == "volume"
    assert read_volume(tmp_path / "ct.npy").shape == (4, 24, 24)


@pytest.mark.parametrize("content", [b"", b"not a numpy file at all", b"\x93NUMPY\x01\x00"])
def test_a_damaged_npy_is_an_input_error(tmp_path, content):
    path = tmp_path / "broken.npy"
    path.write_bytes(content)
    with pytest.raises(InputError, match="as a .npy array"):
        input_kind(path)


def test_npy_archives_objects_and_missing_files_are_input_errors(tmp_path):
    np.savez(tmp_path / "pair.npz", a=np.zeros(3))
    os.replace(tmp_path / "pair.npz", tmp_path / "pair.npy")
    with pytest.raises(InputError, match="npz"):
        input_kind(tmp_path / "pair.npy")
    np.save(tmp_path / "objects.npy", np.array([None, 1], dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match="as a .npy array"):
        input_kind(tmp_path / "objects.npy")
    with pytest.raises(InputError, match="does not exist|No such file"):
        input_kind(tmp_path / "missing.npy")


# ------------------------------------------------------- images, volumes
def test_images_by_suffix(tmp_path):
    image = np.zeros((20, 20), np.uint8)
    for suffix in (".png", ".PNG", ".tif", ".jpg", ".bmp"):
        path = tmp_path / f"disc{suffix}"
        assert cv2.imwrite(str(path), image)
        assert input_kind(path) == "image"
    assert set(IMAGE_SUFFIXES) >= {".png", ".tif", ".jpg", ".bmp"}


def test_volume_files_by_suffix(tmp_path):
    path = write_vti(tmp_path / "ball.vti", ball())
    assert input_kind(path) == "volume"
    assert read_volume(path).shape == (4, 24, 24)
    for name in ("scan.mha", "scan.mhd", "scan.nii", "scan.NII.GZ"):
        assert input_kind(tmp_path / name) == "volume"  # by name: the reader checks the rest


def test_folders_of_inputs_and_dicom_folders(tmp_path):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    (inputs / "notes.doc").write_text("x")
    (inputs / ".hidden.png").write_bytes(b"")
    assert input_kind(inputs) == "volume"  # nothing it can read: a DICOM series, maybe
    (inputs / "ring.dat").write_text("0 0\n1 0\n1 1\n")
    assert input_kind(inputs) == "folder"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert input_kind(empty) == "volume"


def test_an_unknown_suffix_names_the_accepted_ones(tmp_path):
    (tmp_path / "notes.doc").write_text("x")
    with pytest.raises(InputError, match="not a supported input") as caught:
        input_kind(tmp_path / "notes.doc")
    message = str(caught.value)
    for suffix in (*POINT_SUFFIXES, *VOLUME_SUFFIXES, ".png", ".tif"):
        assert suffix in message
    assert not has_input_suffix("notes.doc") and has_input_suffix("a.dat")


def test_every_kind_is_documented():
    assert INPUT_KINDS == ("points", "image", "volume", "folder")
    assert ".dat" in POINT_SUFFIXES and ".npy" in POINT_SUFFIXES


# -------------------------------------------------------- front doors
def test_the_batch_plans_with_the_classifier(tmp_path):
    (tmp_path / "ring.dat").write_text("".join(f"{x} {y}\n" for x, y in ring()))
    np.save(tmp_path / "ct.npy", ball(3))
    np.save(tmp_path / "ring.npy", ring())
    (tmp_path / "notes.doc").write_text("x")
    plan = plan_batch([tmp_path], slices="z")
    kinds = sorted((u.kind, os.path.basename(u.source)) for u in plan.units)
    assert kinds == [
        ("npy-volume", "ct.npy"),
        ("npy-volume", "ct.npy"),
        ("npy-volume", "ct.npy"),
        ("points", "ring.dat"),
        ("points", "ring.npy"),
    ]
    (unit,) = plan_batch([tmp_path / "notes.doc"]).units
    assert unit.kind == "error" and "not a supported input" in unit.error and ".dat" in unit.error


def test_contours_from_a_3d_npy_volume_slice(tmp_path):
    volume = ball()
    np.save(tmp_path / "vol.npy", volume)
    result = contours_from_file(str(tmp_path / "vol.npy"), slice=("z", 1), level=0.0)
    expected = extract_slice_contours(Volume(volume), "z", 1, level=0.0)
    assert result.slice == ("z", 1) and len(result) == len(expected) == 1
    np.testing.assert_allclose(result[0].points, expected[0].points)
    radius = np.hypot(*(result[0].points - (11.7, 11.2)).T)
    assert np.all(np.abs(radius - 6.8) < 0.05)
    again = contours_from_file(tmp_path / "vol.npy", slice="z:1", level=0.0)
    np.testing.assert_allclose(again[0].points, result[0].points)


def test_contours_from_npy_without_slice_or_holding_points(tmp_path):
    np.save(tmp_path / "vol.npy", ball())
    with pytest.raises(InputError, match="choose a slice"):
        contours_from_file(tmp_path / "vol.npy", level=0.0)
    np.save(tmp_path / "ring.npy", ring())
    with pytest.raises(ImageFileError, match="read as points"):
        contours_from_file(tmp_path / "ring.npy")


def test_an_npz_archive_is_refused_by_every_front_door(tmp_path):
    from abff_vtk.errors import AbffError
    from abff_vtk.io.classify import input_kind

    path = tmp_path / "pair.npz"
    np.savez(path, a=np.zeros((4, 8, 8)))
    for call in (lambda: input_kind(path), lambda: contours_from_file(path),
                 lambda: contours_from_file(path, slice="z:1")):  # fmt: skip
        with pytest.raises(AbffError, match=r"\.npz archive.*save the one you mean as \.npy"):
            call()


def test_a_4d_npy_is_refused_naming_what_points_and_volumes_hold(tmp_path):
    from abff_vtk.errors import AbffError

    np.save(tmp_path / "v4.npy", np.zeros((2, 3, 4, 5)))
    with pytest.raises(AbffError, match=r"\(N, 2\).*3-D \[z, y, x\]"):
        load_points(tmp_path / "v4.npy")


def test_a_csv_with_a_byte_order_mark_reads_its_header(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes("\ufeffx,y\n0,0\n1,0\n0,1\n".encode())
    np.testing.assert_array_equal(load_points(path), [[0, 0], [1, 0], [0, 1]])


def test_a_picture_under_an_unknown_suffix_is_refused_listing_the_accepted_ones(tmp_path):
    from abff_vtk.errors import AbffError

    path = tmp_path / "disc.foo"
    image = np.zeros((40, 40), np.uint8)
    cv2.circle(image, (20, 20), 12, 255, -1)
    assert cv2.imwrite(str(tmp_path / "disc.png"), image)
    os.replace(tmp_path / "disc.png", path)  # OpenCV could read it: the name decides
    with pytest.raises(AbffError, match=r"disc\.foo.*not a supported input.*\.png"):
        contours_from_file(path)
