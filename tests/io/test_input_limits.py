"""Bounded inputs and extraction that never crashes (issue 12, sections 3 and 4).

Real files in ``tmp_path``, read by the real OpenCV and VTK: FIFOs and devices
are refused without blocking, headers claiming huge pictures or volumes are
refused before anything is decoded, several pages or frames are refused
instead of silently reading the first, option values are bounded, and noisy
pictures give usable contours (or a clear :class:`ExtractionError`), never a
traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import subprocess
import sys
import threading
import zlib

import cv2
import numpy as np
import pytest

from abff_vtk.errors import AbffError, ExtractionError, ImageFileError, InputError
from abff_vtk.extraction import (
    MAX_MASK_SMOOTHING,
    MAX_NUM_POINTS,
    add_extraction_arguments,
    contours_from_file,
    extract_contours,
    extract_slice_contours,
    resample_contour,
)
from abff_vtk.io import (
    MAX_PIXELS,
    MAX_VOXELS,
    Volume,
    image_header_shape,
    read_image,
    read_volume,
    read_volume_header,
)

# ------------------------------------------------------------------ helpers


def promptly(call, seconds=20.0):
    """Run ``call()`` in a thread; fail if it has not returned within ``seconds``.

    Returns ``(value, exception)``.
    """
    outcome: dict = {}

    def run():
        try:
            outcome["value"] = call()
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            outcome["error"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), f"the call blocked for more than {seconds} s"
    return outcome.get("value"), outcome.get("error")


def png_claiming(path, width, height):
    """A real small PNG whose IHDR claims ``width`` x ``height`` (CRC recomputed)."""
    ok, encoded = cv2.imencode(".png", np.zeros((8, 8), np.uint8))
    assert ok
    data = bytearray(encoded.tobytes())
    assert data[12:16] == b"IHDR"
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    path.write_bytes(bytes(data))
    return path


def nifti(path, shape, dtype=np.int16, *, data=True):
    """A NIfTI-1 single file (``.nii``) of ``shape`` in x, y, z[, t] order, by hand."""
    header = bytearray(348)
    struct.pack_into("<i", header, 0, 348)
    dims = [len(shape), *shape] + [1] * (7 - len(shape))
    struct.pack_into("<8h", header, 40, *dims)
    code = {np.dtype(np.uint8): 2, np.dtype(np.int16): 4, np.dtype(np.float32): 16}
    struct.pack_into("<hh", header, 70, code[np.dtype(dtype)], np.dtype(dtype).itemsize * 8)
    struct.pack_into("<8f", header, 76, 1.0, *([1.0] * 7))
    struct.pack_into("<f", header, 108, 352.0)  # vox_offset
    struct.pack_into("<f", header, 112, 1.0)  # scl_slope
    header[344:348] = b"n+1\0"
    with open(path, "wb") as stream:
        stream.write(bytes(header) + b"\0\0\0\0")
        if data:
            values = np.arange(math.prod(shape)) % 100
            stream.write(values.astype(dtype).tobytes())  # x fastest (Fortran order)
    return path


def noisy_disc(seed, size=64):
    """A grey disc on a grey background with 10 % salt-and-pepper noise."""
    rng = np.random.default_rng(seed)
    image = np.full((size, size), 60, np.uint8)
    cv2.circle(image, (size // 2, size // 2), size // 3, 190, -1, lineType=cv2.LINE_AA)
    noise = rng.random(image.shape)
    image[noise < 0.05] = 0
    image[noise > 0.95] = 255
    return image


def assert_usable(result):
    """Every contour has 3+ finite points, an area, the right turn, and all are simple."""
    from abff_vtk.points import as_contours

    for contour in result:
        points = contour.points
        assert points.shape[0] >= 3 and np.all(np.isfinite(points))
        assert contour.area > 0 and math.isfinite(contour.area)
        x, y = points.T
        signed = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        assert (signed < 0) == contour.is_hole
    # the fitter's own check: no contour crosses or touches itself or another one
    as_contours([c.points for c in result])


# ------------------------------------------------- FIFOs, devices, folders


def test_fifo_image_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "x.png"
    os.mkfifo(fifo)
    for call in (
        lambda: read_image(fifo),
        lambda: contours_from_file(fifo),
        lambda: image_header_shape(fifo),
    ):
        _, error = promptly(call)
        assert isinstance(error, ImageFileError), error
        assert "FIFO" in str(error) and "x.png" in str(error)


def test_fifo_volumes_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "scan.nii"
    os.mkfifo(fifo)
    for call in (lambda: read_volume(fifo), lambda: contours_from_file(fifo, slice="z:0")):
        _, error = promptly(call)
        assert isinstance(error, ImageFileError) and "FIFO" in str(error), error
    # the data file a .mhd header names is an input too
    os.mkfifo(tmp_path / "data.raw")
    header = tmp_path / "scan.mhd"
    header.write_text(
        "ObjectType = Image\nNDims = 3\nDimSize = 3 3 3\nElementType = MET_SHORT\n"
        "ElementDataFile = data.raw\n"
    )
    _, error = promptly(lambda: read_volume(header))
    assert isinstance(error, ImageFileError) and "FIFO" in str(error), error


def test_fifo_through_the_command_line_exits_promptly(tmp_path, capsys):
    from abff_vtk.cli import main

    fifo = tmp_path / "x.png"
    os.mkfifo(fifo)
    for command in ("extract", "fit"):
        argv = [command, str(fifo), "-o", str(tmp_path / "out.csv")]
        status, error = promptly(lambda argv=argv: main(argv))
        assert error is None and status == 1, (status, error)
        err = capsys.readouterr().err
        assert "FIFO" in err and "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == ["x.png"]


@pytest.mark.parametrize("name", ["zero.png", "zero.tif", "zero.nii"])
def test_link_to_dev_zero_is_refused(tmp_path, name):
    link = tmp_path / name
    link.symlink_to("/dev/zero")
    calls = [lambda: read_volume(link), lambda: contours_from_file(link, slice="z:0")]
    if not name.endswith(".nii"):
        calls = [lambda: read_image(link), lambda: contours_from_file(link)]
    for call in calls:
        _, error = promptly(call)
        assert isinstance(error, ImageFileError), error
        assert "character device" in str(error)


def test_folder_given_as_an_image(tmp_path):
    with pytest.raises(ImageFileError, match="is a folder"):
        read_image(tmp_path)


# -------------------------------------------------------- pixels, headers


def test_huge_png_header_is_refused_before_decoding(tmp_path):
    path = png_claiming(tmp_path / "huge.png", 30000, 30000)
    assert path.stat().st_size < 1000
    assert image_header_shape(path) == (30000, 30000)
    for call in (lambda: read_image(path), lambda: contours_from_file(path)):
        value, error = promptly(call)
        assert isinstance(error, ImageFileError), (value, error)
        text = str(error)
        assert "30000 x 30000 = 900,000,000 pixels (from its header)" in text
        assert f"{MAX_PIXELS:,}" in text and "max_pixels" in text


def test_huge_headers_of_other_formats(tmp_path):
    image = np.zeros((16, 24), np.uint8)
    # JPEG: the SOF0 segment's height and width
    ok, encoded = cv2.imencode(".jpg", image)
    data = bytearray(encoded.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", 60000, 60000)
    jpeg = tmp_path / "huge.jpg"
    jpeg.write_bytes(bytes(data))
    # BMP: width and height of the BITMAPINFOHEADER (height negative: top-down)
    ok, encoded = cv2.imencode(".bmp", image)
    data = bytearray(encoded.tobytes())
    data[18:26] = struct.pack("<ii", 40000, -40000)
    bmp = tmp_path / "huge.bmp"
    bmp.write_bytes(bytes(data))
    # TIFF, big-endian, by hand: one directory with ImageWidth and ImageLength
    entries = [(256, 4, 1, 50000), (257, 4, 1, 50000), (258, 3, 1, 8 << 16), (259, 3, 1, 1 << 16)]
    tiff = tmp_path / "huge.tif"
    tiff.write_bytes(
        b"MM\0*" + struct.pack(">I", 8) + struct.pack(">H", len(entries))
        + b"".join(struct.pack(">HHII", *e) for e in entries) + struct.pack(">I", 0)
    )  # fmt: skip
    for path, side in ((jpeg, 60000), (bmp, 40000), (tiff, 50000)):
        assert image_header_shape(path) == (side, side), path
        with pytest.raises(ImageFileError, match=rf"{side} x {side} = .* \(from its header\)"):
            read_image(path)


@pytest.mark.parametrize(
    "suffix", [".png", ".jpg", ".bmp", ".tif", ".webp", ".pgm", ".ppm", ".pbm", ".ras"]
)
def test_header_shape_matches_the_decoded_image(tmp_path, suffix):
    rng = np.random.default_rng(3)
    image = (rng.random((37, 53, 3)) * 255).astype(np.uint8)
    if suffix in (".pgm", ".pbm"):
        image = image[:, :, 0]
    path = tmp_path / f"picture{suffix}"
    assert cv2.imwrite(str(path), image)
    assert image_header_shape(path) == read_image(path).shape[:2] == (37, 53)


def test_unknown_format_is_checked_after_decoding(tmp_path):
    path = tmp_path / "float.pfm"  # a format image_header_shape does not parse
    assert cv2.imwrite(str(path), np.ones((30, 40, 3), np.float32))
    assert image_header_shape(path) is None
    assert read_image(path).shape[:2] == (30, 40)
    with pytest.raises(ImageFileError, match=r"40 x 30 = 1,200 pixels, more than the limit"):
        read_image(path, max_pixels=1000)
    text = tmp_path / "notes.png"
    text.write_text("not a picture")
    assert image_header_shape(text) is None


def test_max_pixels_override(tmp_path):
    image = np.zeros((40, 50), np.uint8)
    cv2.circle(image, (25, 20), 12, 255, -1)
    path = tmp_path / "disc.png"
    assert cv2.imwrite(str(path), image)
    with pytest.raises(ImageFileError, match="max_pixels"):
        read_image(path, max_pixels=1999)
    with pytest.raises(ImageFileError, match="50 x 40 = 2,000 pixels"):
        contours_from_file(path, max_pixels=1999)
    assert read_image(path, max_pixels=2000).shape == (40, 50)
    assert len(contours_from_file(path, max_pixels=2000)) == 1
    for bad in (0, -1, True, 2.5, "many", None):
        with pytest.raises(InputError, match="max_pixels"):
            read_image(path, max_pixels=bad)
        with pytest.raises(InputError, match="max_pixels"):
            contours_from_file(path, max_pixels=bad)


# ---------------------------------------------------------- pages, frames


def test_multi_page_tiff_is_refused(tmp_path):
    path = tmp_path / "stack.tif"
    pages = [np.full((10, 12), 40 * i, np.uint8) for i in range(3)]
    assert cv2.imwritemulti(str(path), pages)
    for call in (lambda: read_image(path), lambda: contours_from_file(path)):
        with pytest.raises(ImageFileError) as caught:
            call()
        assert "multi-page TIFF with 3 pages" in str(caught.value)
        assert "tiffsplit" in str(caught.value)
    single = tmp_path / "single.tif"
    assert cv2.imwritemulti(str(single), pages[:1])
    assert read_image(single).shape == (10, 12)


@pytest.mark.skipif(not hasattr(cv2, "imwriteanimation"), reason="OpenCV without animations")
@pytest.mark.parametrize("suffix", [".png", ".webp"])
def test_animated_pictures_are_refused(tmp_path, suffix):
    animation = cv2.Animation()
    animation.frames = [np.full((8, 9, 3), 40 * i, np.uint8) for i in range(4)]
    animation.durations = [100] * 4
    path = tmp_path / f"moving{suffix}"
    if not cv2.imwriteanimation(str(path), animation):
        pytest.skip(f"OpenCV cannot write animated {suffix}")
    with pytest.raises(ImageFileError, match="animated .* with 4 frames"):
        read_image(path)


# --------------------------------------------------------------- volumes


def test_nifti_three_d_is_read_and_four_d_is_refused(tmp_path):
    three = nifti(tmp_path / "three.nii", (6, 5, 4))
    volume = read_volume(three)
    assert volume.shape == (4, 5, 6)
    expected = (np.arange(120) % 100).reshape(4, 5, 6)
    assert np.array_equal(volume.array, expected)
    assert read_volume_header(three).shape == (4, 5, 6)

    four = nifti(tmp_path / "four.nii", (6, 5, 4, 3))
    header = read_volume_header(four)
    assert header.shape == (4, 5, 6) and header.frames == 3
    for call in (lambda: read_volume(four), lambda: contours_from_file(four, slice="z:1")):
        with pytest.raises(ImageFileError) as caught:
            call()
        text = str(caught.value)
        assert "4-D NIfTI" in text and "3 frames (0..2)" in text and "frame" in text


def test_four_d_metaimage_is_refused_without_crashing(tmp_path):
    """VTK's MetaImage reader crashes the process on Update() of a 4-D file."""
    path = tmp_path / "four.mha"
    path.write_bytes(
        b"ObjectType = Image\nNDims = 4\nDimSize = 6 5 4 3\nElementType = MET_SHORT\n"
        b"ElementDataFile = LOCAL\n" + np.arange(360, dtype=np.int16).tobytes()
    )
    code = (
        "import sys\nfrom abff_vtk.io import read_volume\n"
        f"try:\n    read_volume({str(path)!r})\nexcept Exception as exc:\n"
        "    print(type(exc).__name__, exc)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("ImageFileError") and "3 frames (0..2)" in run.stdout


def test_huge_volume_headers_are_refused_before_reading(tmp_path):
    huge = nifti(tmp_path / "huge.nii", (30000, 30000, 30000), data=False)
    assert read_volume_header(huge).voxels == 30000**3
    for call in (lambda: read_volume(huge), lambda: contours_from_file(huge, slice="z:0")):
        value, error = promptly(call)
        assert isinstance(error, ImageFileError), (value, error)
        assert "voxels (from its header)" in str(error) or "pixels (from its header)" in str(error)
    with pytest.raises(ImageFileError, match=f"more than the limit of {MAX_VOXELS:,}"):
        read_volume(huge)
    (tmp_path / "huge.raw").write_bytes(b"\0" * 64)
    mhd = tmp_path / "huge.mhd"
    mhd.write_text(
        "ObjectType = Image\nNDims = 3\nDimSize = 4000 4000 4000\nElementType = MET_SHORT\n"
        "ElementDataFile = huge.raw\n"
    )
    with pytest.raises(ImageFileError, match="voxels .from its header"):
        read_volume(mhd)


def test_slice_pixel_limit_from_the_volume_header(tmp_path):
    volume = nifti(tmp_path / "wide.nii", (300, 200, 3))  # a z slice has 60000 pixels
    with pytest.raises(ImageFileError, match=r"z slice .* 300 x 200 = 60,000 pixels"):
        contours_from_file(volume, slice="z:1", max_pixels=50000)
    result = contours_from_file(volume, slice="y:1", level=50.0, max_pixels=50000)
    assert len(result) >= 1


def test_max_voxels_override(tmp_path):
    path = nifti(tmp_path / "small.nii", (6, 5, 4))
    with pytest.raises(ImageFileError, match="6 x 5 x 4 = 120 voxels"):
        read_volume(path, max_voxels=119)
    assert read_volume(path, max_voxels=120).shape == (4, 5, 6)
    for bad in (0, -3, False, 1.5):
        with pytest.raises(InputError, match="max_voxels"):
            read_volume(path, max_voxels=bad)


def test_sparse_npy_claiming_a_huge_shape(tmp_path):
    sparse = tmp_path / "sparse.npy"
    array = np.lib.format.open_memmap(sparse, mode="w+", dtype=np.uint8, shape=(1100, 1100, 1000))
    del array
    assert os.stat(sparse).st_blocks * 512 < 1 << 20  # a few kB on disk
    header = read_volume_header(sparse)
    assert header.shape == (1100, 1100, 1000) and header.voxels == 1_210_000_000
    value, error = promptly(lambda: read_volume(sparse))
    assert isinstance(error, ImageFileError), (value, error)
    assert "1,210,000,000 voxels (from its header)" in str(error)
    # a header alone, with no data after it
    lying = tmp_path / "lying.npy"
    with open(lying, "wb") as stream:
        header = {"descr": "<f8", "fortran_order": False, "shape": (100000, 100000, 100)}
        np.lib.format.write_array_header_1_0(stream, header)
    with pytest.raises(ImageFileError, match="truncated"):
        read_volume_header(lying)
    with pytest.raises(ImageFileError, match="truncated"):
        read_volume(lying)
    # a real small one is read, with unit spacing
    small = tmp_path / "small.npy"
    np.save(small, np.arange(60, dtype=np.int16).reshape(3, 4, 5))
    volume = read_volume(small)
    assert volume.shape == (3, 4, 5) and int(volume.array[2, 3, 4]) == 59
    np.save(tmp_path / "points.npy", np.zeros((10, 2)))
    with pytest.raises(ImageFileError, match="not a 3-D"):
        read_volume(tmp_path / "points.npy")


def test_huge_spacing_from_a_volume_is_refused():
    z, y, x = np.mgrid[0:8, 0:12, 0:12]
    ball = 4.0 - np.sqrt((x - 6.0) ** 2 + (y - 6.0) ** 2 + (z - 4.0) ** 2)
    volume = Volume(ball, spacing=(1e300, 1e300, 1e300))
    with pytest.raises(InputError, match="beyond"):
        extract_slice_contours(volume, "z", 4, level=0.0)
    fine = extract_slice_contours(Volume(ball, spacing=(1e100,) * 3), "z", 4, level=0.0)
    assert math.isfinite(fine[0].area) and np.all(np.isfinite(fine[0].points))


# ------------------------------------------------------- extraction faults


@pytest.mark.parametrize("seed", range(20))
def test_salt_and_pepper_discs_give_usable_contours(seed):
    image = noisy_disc(seed)
    for options in ({}, {"contours": "all"}, {"contours": "all", "invert": True}):
        try:
            result = extract_contours(image, **options)
        except ExtractionError as exc:
            assert "--level" in str(exc)
            continue
        assert_usable(result)
        for item in result.skipped:
            assert item.reason


def test_noisy_grey_pictures_never_crash():
    rng = np.random.default_rng(12)
    for trial in range(24):
        rows, cols = rng.integers(2, 48, 2)
        kind = trial % 4
        if kind == 0:  # uint8 noise: many pixels exactly at Otsu's integer level
            image = rng.integers(0, 256, (rows, cols)).astype(np.uint8)
        elif kind == 1:  # a few grey values, foreground touching the border
            image = rng.integers(0, 3, (rows, cols)).astype(np.uint8) * 100
        elif kind == 2:  # a smooth field quantised to 8 values (plateaus at the level)
            image = np.round(cv2.GaussianBlur(rng.random((rows, cols)), (0, 0), 2) * 8)
        else:  # values within rounding of one another
            image = rng.choice([0.0, 0.5, 1.0, 1.0 + 1e-15], (rows, cols))
        levels = [None, float(rng.choice(np.unique(image)))]
        for level in levels:
            for options in ({}, {"contours": "all"}, {"contours": "all", "invert": True}):
                try:
                    result = extract_contours(image, level=level, **options)
                except (ExtractionError, InputError) as exc:
                    assert isinstance(exc, AbffError)
                    continue
                assert_usable(result)


def test_one_pixel_hole_at_the_level_is_skipped_with_a_reason():
    image = np.zeros((30, 30), np.uint8)
    image[5:25, 5:25] = 200
    image[15, 15] = 100  # exactly at the level: background, but of no size
    image[10, 10] = 99  # just below the level: a tiny but real hole
    result = extract_contours(image, level=100.0, min_area=0, min_width=0)
    assert [c.is_hole for c in result] == [False, True]
    assert len(result[1]) == 4 and 0 < result[1].area < 1e-3
    (skipped,) = result.skipped
    assert skipped.is_hole and "degenerate" in skipped.reason and "--min-area" in skipped.reason
    assert_usable(result)


def test_only_degenerate_contours_raise_a_clear_error():
    image = np.zeros((20, 20))
    image[10, 10] = 1.0 + 1e-15  # a speck within rounding of the level
    image[3, 3] = 0.5  # three values: a grey image, not a binary mask
    with pytest.raises(ExtractionError) as caught:
        extract_contours(image, level=1.0, min_area=0, min_width=0)
    text = str(caught.value)
    assert "no usable contour" in text and "degenerate" in text
    assert "--level" in text and "--invert" in text and "--min-area" in text


def test_noisy_picture_through_the_command_line(tmp_path, capsys):
    from abff_vtk.cli import main

    path = tmp_path / "noisy.png"
    assert cv2.imwrite(str(path), noisy_disc(7, size=96))
    assert main(["extract", str(path), "-o", str(tmp_path / "p.csv")]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    written = sorted(tmp_path.glob("p*.csv"))  # one file per contour (outline and holes)
    assert written
    for name in written:
        points = np.loadtxt(name, delimiter=",", skiprows=1, ndmin=2)
        assert points.shape[0] >= 3 and np.all(np.isfinite(points))


@pytest.mark.slow
def test_noisy_picture_fitted_through_the_command_line(tmp_path, capsys):
    from abff_vtk.cli import main

    path = tmp_path / "noisy.png"
    assert cv2.imwrite(str(path), noisy_disc(3, size=64))
    status = main(["fit", str(path), "-o", str(tmp_path / "x.json"), "--all-contours"])
    assert status in (0, 3), capsys.readouterr().err
    assert any(name.endswith(".json") for name in os.listdir(tmp_path))


SKIMAGE_PICTURES = ("coins", "camera", "text", "clock", "page", "microaneurysms")


@pytest.mark.parametrize("name", SKIMAGE_PICTURES)
def test_real_grey_photographs(tmp_path, name):
    data = pytest.importorskip("skimage.data")
    try:
        picture = getattr(data, name)()
    except Exception as exc:  # noqa: BLE001 - a picture that needs a download
        pytest.skip(f"skimage.data.{name} is not available offline: {exc}")
    if picture.ndim == 3:
        picture = cv2.cvtColor(picture, cv2.COLOR_RGB2BGR)
    path = tmp_path / f"{name}.png"
    assert cv2.imwrite(str(path), picture)
    for options in ({}, {"contours": "all"}):
        try:
            result = contours_from_file(path, **options)
        except ExtractionError:
            continue
        assert_usable(result)


# ------------------------------------------------------------ option limits


def test_option_limits_in_the_api():
    image = np.zeros((30, 30), np.uint8)
    cv2.circle(image, (15, 15), 9, 255, -1)
    for bad in (2, MAX_NUM_POINTS + 1, 2.5, True, math.nan, math.inf, "40"):
        with pytest.raises(InputError, match="num_points"):
            extract_contours(image, num_points=bad)
    assert len(extract_contours(image, num_points=MAX_NUM_POINTS)[0]) == MAX_NUM_POINTS
    for bad in (0, -1.0, math.nan, math.inf, True, "1"):
        with pytest.raises(InputError, match="spacing"):
            extract_contours(image, spacing=bad)
    with pytest.raises(InputError, match=f"more than the limit of {MAX_NUM_POINTS}"):
        extract_contours(image, spacing=1e-300)
    with pytest.raises(InputError, match="at least"):
        resample_contour([[0, 0], [1, 0], [1, 1]], spacing=1e-9)
    for bad in (-1, MAX_MASK_SMOOTHING + 1, 2.5, math.nan, True):
        with pytest.raises(InputError, match="mask_smoothing"):
            extract_contours(image, mask_smoothing=bad)
    assert len(extract_contours(image, mask_smoothing=MAX_MASK_SMOOTHING)) == 1
    for bad in (math.inf, -1.0, math.nan):
        with pytest.raises(InputError, match="min_area"):
            extract_contours(image, min_area=bad)


def test_option_limits_on_the_command_line():
    parser = argparse.ArgumentParser()
    add_extraction_arguments(parser)
    for bad in (
        ["--num-points", "2"],
        ["--num-points", str(MAX_NUM_POINTS + 1)],
        ["--num-points", "1e3"],
        ["--spacing", "0"],
        ["--spacing", "nan"],
        ["--spacing", "inf"],
        ["--mask-smoothing", "-1"],
        ["--mask-smoothing", str(MAX_MASK_SMOOTHING + 1)],
        ["--min-area", "inf"],
        ["--min-area", "-2"],
        ["--level", "nan"],
        ["--pixel-spacing", "nan"],
    ):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)
    args = parser.parse_args(["--num-points", "4", "--mask-smoothing", "0", "--min-area", "0"])
    assert (args.num_points, args.mask_smoothing, args.min_area) == (4, 0, 0.0)


@pytest.mark.parametrize(
    "spacing, origin, match",
    [
        (1e300, None, "beyond"),
        (1e-200, None, "underflow"),
        (1e-3, (1e12, 0.0), "cannot resolve a pixel"),
        (0.0, None, "positive"),
        (math.nan, None, "finite"),
        (-1.0, None, "positive"),
    ],
)
def test_extreme_pixel_spacings_are_refused(spacing, origin, match):
    image = np.zeros((40, 40), np.uint8)
    cv2.circle(image, (20, 20), 10, 255, -1)
    with pytest.raises(InputError, match=match):
        extract_contours(image, pixel_spacing=spacing, origin=origin)


def test_large_but_finite_pixel_spacing_gives_finite_results():
    image = np.zeros((40, 40), np.uint8)
    cv2.circle(image, (20, 20), 10, 255, -1)
    (small,) = extract_contours(image)
    (large,) = extract_contours(image, pixel_spacing=1e100)
    assert np.all(np.isfinite(large.points)) and math.isfinite(large.area)
    assert large.area == pytest.approx(small.area * 1e200, rel=1e-9)
    assert large.perimeter == pytest.approx(small.perimeter * 1e100, rel=1e-9)
