"""2-D image files: their size from the header alone, and reading them with OpenCV.

The header parsers read a few bytes of a file (a JPEG's segment headers, a
TIFF's directories), so a picture that is too large, or a file that holds
several images (multi-page TIFF, animated PNG, WebP or GIF), is refused before
it is decoded.
"""

from __future__ import annotations

import os
import re
import struct
from typing import Any, NamedTuple

import numpy as np

from ..errors import ImageFileError
from ..files import check_input_file
from .arguments import _file_name, _limit

__all__ = ["IMAGE_SUFFIXES", "MAX_PIXELS", "image_header_shape", "too_many_pixels", "read_image"]


IMAGE_SUFFIXES = (
    ".png", ".jpg", ".jpeg", ".jpe", ".tif", ".tiff", ".bmp", ".dib",
    ".pbm", ".pgm", ".ppm", ".pnm", ".webp", ".jp2", ".sr", ".ras",
)  # fmt: skip
"""File suffixes read as 2-D images (with OpenCV)."""

MAX_PIXELS = 25_000_000
"""Largest picture (rows x columns) read or extracted by default.

Extraction needs about 36 bytes per pixel (a 10000 x 10000 mask: 3.5 GB), so a
file whose header claims more pixels is refused before it is decoded.  Raise it
with the ``max_pixels`` keyword of :func:`read_image` and
:func:`abff_vtk.extraction.contours_from_file`."""


class _Header(NamedTuple):
    """What an image file's header says: format, size of the first image, images."""

    format: str
    rows: int
    cols: int
    pages: int = 1  # full-resolution pages or animation frames; 0 when not known


class _Reader:
    """Bounded random access to the first bytes of a file (never more than asked)."""

    def __init__(self, stream: Any, size: int) -> None:
        self.stream, self.size = stream, size

    def at(self, offset: int, count: int) -> bytes:
        if offset < 0 or offset >= self.size:
            return b""
        self.stream.seek(offset)
        return self.stream.read(count)


_MAX_CHUNKS = 100_000  # chunks, segments or directories walked in one header


def _png_header(read: _Reader) -> _Header | None:
    head = read.at(0, 24)
    if len(head) < 24 or head[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", head[16:24])
    frames, offset = 1, 8
    for _ in range(_MAX_CHUNKS):  # an acTL chunk (animated PNG) comes before IDAT
        chunk = read.at(offset, 16)
        if len(chunk) < 8 or chunk[4:8] in (b"IDAT", b"IEND"):
            break
        length = struct.unpack(">I", chunk[:4])[0]
        if chunk[4:8] == b"acTL" and len(chunk) >= 12:
            frames = max(1, struct.unpack(">I", chunk[8:12])[0])
            break
        offset += 12 + length
    return _Header("PNG", height, width, frames)


_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def _jpeg_header(read: _Reader) -> _Header | None:
    offset = 2
    for _ in range(_MAX_CHUNKS):
        head = read.at(offset, 9)
        if len(head) < 2 or head[0] != 0xFF:
            return None
        marker = head[1]
        if marker == 0xFF:  # fill byte
            offset += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no length
            offset += 2
            continue
        if marker in (0xD9, 0xDA) or len(head) < 4:  # end of image, start of scan
            return None
        length = struct.unpack(">H", head[2:4])[0]
        if marker in _JPEG_SOF:
            if len(head) < 9:
                return None
            height, width = struct.unpack(">HH", head[5:9])
            return _Header("JPEG", height, width) if height else None  # 0: set by a DNL later
        if length < 2:
            return None
        offset += 2 + length
    return None


def _bmp_header(read: _Reader) -> _Header | None:
    head = read.at(0, 26)
    if len(head) < 18:
        return None
    size = struct.unpack("<I", head[14:18])[0]
    if size == 12 and len(head) >= 22:  # OS/2 BITMAPCOREHEADER
        width, height = struct.unpack("<HH", head[18:22])
    elif size >= 40 and len(head) >= 26:
        width, height = struct.unpack("<ii", head[18:26])
    else:
        return None
    return _Header("BMP", abs(height), abs(width))


_TIFF_TYPES = {3: ("H", 2), 4: ("I", 4), 16: ("Q", 8), 8: ("h", 2), 9: ("i", 4), 1: ("B", 1)}


def _tiff_header(read: _Reader) -> _Header | None:
    head = read.at(0, 16)
    order = "<" if head[:2] == b"II" else ">"
    big = struct.unpack(order + "H", head[2:4])[0] == 43
    if big:
        if len(head) < 16:
            return None
        offset = struct.unpack(order + "Q", head[8:16])[0]
        count_format, entry_size, offset_format = "Q", 20, "Q"
    else:
        offset = struct.unpack(order + "I", head[4:8])[0]
        count_format, entry_size, offset_format = "H", 12, "I"
    count_size = struct.calcsize(order + count_format)
    value_size = struct.calcsize(order + offset_format)
    first: tuple[int, int] | None = None
    pages, seen = 0, set()
    while offset and offset not in seen and len(seen) < _MAX_CHUNKS:
        seen.add(offset)
        raw = read.at(offset, count_size)
        if len(raw) < count_size:
            break
        entries = struct.unpack(order + count_format, raw)[0]
        if entries > 65535:  # no real directory has more tags
            break
        table = read.at(offset + count_size, entries * entry_size + value_size)
        if len(table) < entries * entry_size:
            break
        tags: dict[int, int] = {}
        for i in range(entries):
            entry = table[i * entry_size : (i + 1) * entry_size]
            tag, kind = struct.unpack(order + "HH", entry[:4])
            if tag not in (254, 255, 256, 257) or kind not in _TIFF_TYPES:
                continue
            code, size = _TIFF_TYPES[kind]
            start = 12 if big else 8  # after the tag, type and count
            tags[tag] = struct.unpack(order + code, entry[start : start + size])[0]
        if 256 in tags and 257 in tags:
            reduced = bool(tags.get(254, 0) & 1) or tags.get(255) == 2
            if first is None:
                first = (int(tags[257]), int(tags[256]))
            if not reduced or pages == 0:
                pages += 1
        rest = table[entries * entry_size : entries * entry_size + value_size]
        if len(rest) < value_size:
            break
        offset = struct.unpack(order + offset_format, rest)[0]
    if first is None:
        return None
    return _Header("TIFF", first[0], first[1], max(pages, 1))


def _pnm_header(read: _Reader) -> _Header | None:
    text = read.at(0, 4096)
    kind = text[:2]
    if kind == b"P7":  # PAM: WIDTH and HEIGHT lines before ENDHDR
        width = re.search(rb"^\s*WIDTH\s+(\d+)", text, re.MULTILINE)
        height = re.search(rb"^\s*HEIGHT\s+(\d+)", text, re.MULTILINE)
        if width is None or height is None:
            return None
        return _Header("PAM", int(height.group(1)), int(width.group(1)))
    body = re.sub(rb"#[^\n\r]*", b" ", text[2:])  # comments
    numbers = re.match(rb"\s+(\d+)\s+(\d+)", body)
    if numbers is None:
        return None
    return _Header("PNM", int(numbers.group(2)), int(numbers.group(1)))


def _webp_header(read: _Reader) -> _Header | None:
    head = read.at(0, 30)
    if len(head) < 30:
        return None
    kind = head[12:16]
    if kind == b"VP8 " and head[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", head[26:30])
        return _Header("WebP", height & 0x3FFF, width & 0x3FFF)
    if kind == b"VP8L" and head[20] == 0x2F:
        bits = struct.unpack("<I", head[21:25])[0]
        return _Header("WebP", ((bits >> 14) & 0x3FFF) + 1, (bits & 0x3FFF) + 1)
    if kind == b"VP8X":
        width = int.from_bytes(head[24:27], "little") + 1
        height = int.from_bytes(head[27:30], "little") + 1
        frames = 1
        if head[20] & 0x02:  # animation: count the ANMF chunks
            frames, offset = 0, 12
            for _ in range(_MAX_CHUNKS):
                chunk = read.at(offset, 8)
                if len(chunk) < 8:
                    break
                frames += chunk[:4] == b"ANMF"
                offset += 8 + ((struct.unpack("<I", chunk[4:8])[0] + 1) & ~1)
            frames = max(frames, 1)
        return _Header("WebP", height, width, frames)
    return None


def _jpeg2000_header(read: _Reader) -> _Header | None:
    head = read.at(0, 12)
    if head[:4] == b"\xff\x4f\xff\x51":  # raw codestream: the SIZ segment
        siz = read.at(0, 24)
        if len(siz) < 24:
            return None
        xsiz, ysiz, xo, yo = struct.unpack(">IIII", siz[8:24])
        return _Header("JPEG 2000", max(ysiz - yo, 0), max(xsiz - xo, 0))
    offset, end = 0, read.size
    for _ in range(_MAX_CHUNKS):  # boxes: jp2h holds ihdr (height, width)
        box = read.at(offset, 16)
        if len(box) < 8:
            return None
        length, kind = struct.unpack(">I4s", box[:8])
        header = 8
        if length == 1 and len(box) >= 16:
            length, header = struct.unpack(">Q", box[8:16])[0], 16
        elif length == 0:
            length = end - offset
        if kind == b"jp2h":  # a super box: look inside
            offset += header
            continue
        if kind == b"ihdr":
            size = read.at(offset + header, 8)
            if len(size) < 8:
                return None
            height, width = struct.unpack(">II", size)
            return _Header("JPEG 2000", height, width)
        if length < header:
            return None
        offset += length
    return None


def _gif_header(read: _Reader) -> _Header | None:
    head = read.at(0, 10)
    if len(head) < 10:
        return None
    width, height = struct.unpack("<HH", head[6:10])
    return _Header("GIF", height, width, 0)  # frames: counted by OpenCV after the size check


def _sun_header(read: _Reader) -> _Header | None:
    head = read.at(0, 12)
    if len(head) < 12:
        return None
    width, height = struct.unpack(">II", head[4:12])
    return _Header("Sun raster", height, width)


_SIGNATURES = (
    (b"\x89PNG\r\n\x1a\n", _png_header),
    (b"\xff\xd8", _jpeg_header),
    (b"BM", _bmp_header),
    (b"II*\x00", _tiff_header),
    (b"MM\x00*", _tiff_header),
    (b"II+\x00", _tiff_header),
    (b"MM\x00+", _tiff_header),
    (b"\xff\x4f\xff\x51", _jpeg2000_header),
    (b"\x00\x00\x00\x0cjP  ", _jpeg2000_header),
    (b"GIF87a", _gif_header),
    (b"GIF89a", _gif_header),
    (b"\x59\xa6\x6a\x95", _sun_header),
)


def _image_header(name: str, size: int) -> _Header | None:
    try:
        with open(name, "rb") as stream:
            read = _Reader(stream, size)
            head = read.at(0, 16)
            parser = next((f for magic, f in _SIGNATURES if head.startswith(magic)), None)
            if parser is None and head[:4] == b"RIFF" and head[8:12] == b"WEBP":
                parser = _webp_header
            if parser is None and len(head) > 2 and head[:1] == b"P" and head[1:2] in b"1234567":
                parser = _pnm_header
            if parser is None:
                return None
            header = parser(read)
    except (OSError, struct.error, ValueError, IndexError, OverflowError):
        return None  # a damaged header: the size is checked after decoding
    if header is None or header.rows <= 0 or header.cols <= 0:
        return None
    return header


def image_header_shape(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(rows, columns)`` of an image file, read from its header without decoding it.

    Understands PNG (animated or not), JPEG, BMP, TIFF and BigTIFF (the first
    page), WebP, JPEG 2000, GIF, PBM/PGM/PPM/PAM and Sun raster files,
    recognised by their first bytes whatever the file's suffix (as OpenCV
    does).  Reads a few bytes only (a JPEG's segment headers, a TIFF's
    directories), so it is cheap on any file, however large the image it claims.

    Parameters
    ----------
    path : str or path-like
        The image file.  It is checked first with
        :func:`abff_vtk.files.check_input_file`, so a FIFO, a device or a folder
        is refused instead of blocking.

    Returns
    -------
    (int, int) or None
        The height and width of the (first) image, or None when the format is
        not one of the above or its header is damaged; the size is then known
        only after decoding (OpenCV refuses more than ``CV_IO_MAX_IMAGE_PIXELS``
        pixels, 2**30 by default).

    Raises
    ------
    ImageFileError
        The path is missing, not a regular file, unreadable or larger than
        :data:`abff_vtk.files.MAX_INPUT_BYTES`.

    See Also
    --------
    read_image : refuses pictures of more than ``max_pixels`` with this size.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.io import image_header_shape
    >>> folder = tempfile.mkdtemp()
    >>> for suffix in (".png", ".jpg", ".bmp", ".tif"):
    ...     path = os.path.join(folder, "wide" + suffix)
    ...     _ = cv2.imwrite(path, np.zeros((30, 70), np.uint8))
    ...     print(suffix, image_header_shape(path))
    .png (30, 70)
    .jpg (30, 70)
    .bmp (30, 70)
    .tif (30, 70)
    >>> text = os.path.join(folder, "notes.png")
    >>> _ = open(text, "w").write("not a picture")
    >>> print(image_header_shape(text))
    None
    """
    name = _file_name(path, "image file")
    info = check_input_file(name, error=ImageFileError, what="image file")
    header = _image_header(name, info.st_size)
    return None if header is None else (header.rows, header.cols)


def too_many_pixels(
    rows: int, cols: int, source: str, limit: int = MAX_PIXELS, when: str = ""
) -> ImageFileError:
    """The error for a picture of ``rows x cols`` pixels over ``limit`` (not raised here).

    Examples
    --------
    >>> from abff_vtk.io import too_many_pixels
    >>> str(too_many_pixels(6000, 5000, "'big.png'", 25_000_000)).split(",")[0]
    "'big.png' is 5000 x 6000 = 30"
    """
    count = rows * cols
    return ImageFileError(
        f"{source} is {cols} x {rows} = {count:,} pixels{when}, more than the limit of "
        f"{limit:,} (extraction needs about 36 bytes per pixel, {36 * count / 1e9:.1f} GB "
        "here): downsample or crop the picture, or raise max_pixels (--max-pixels on the "
        "command line)"
    )


def _many_images(name: str, header: _Header) -> ImageFileError:
    what = "pages" if header.format == "TIFF" else "frames"
    if header.format == "TIFF":
        how = (
            "split it into single-page files (for example with libtiff's tiffsplit, or in "
            "Python: ok, pages = cv2.imreadmulti(path, flags=cv2.IMREAD_UNCHANGED); "
            "cv2.imwrite('page0.tif', pages[0]))"
        )
    else:
        how = (
            "save the frame you want as a still image (for example in Python: "
            "cv2.imreadanimation(path) gives the frames; cv2.imwrite('frame0.png', frame))"
        )
    kind = "a multi-page TIFF" if header.format == "TIFF" else f"an animated {header.format}"
    return ImageFileError(
        f"{name!r} is {kind} with {header.pages} {what}; only single images are read "
        f"(OpenCV would silently take the first of the {header.pages}): {how}"
    )


def read_image(path: str | os.PathLike[str], *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read an image file as OpenCV does, without any conversion.

    Parameters
    ----------
    path : str or path-like
        A PNG, JPEG, TIFF, BMP, ... file (one image: multi-page TIFFs and
        animated PNG, WebP or GIF files are refused).
    max_pixels : int
        Refuse pictures with more pixels (rows x columns) than this, from the
        file's header before decoding when :func:`image_header_shape` knows the
        format, after decoding otherwise.  Default :data:`MAX_PIXELS`.

    Returns
    -------
    numpy.ndarray
        ``(rows, columns)`` for grey images, ``(rows, columns, channels)`` for
        colour ones, channels in OpenCV's order (blue, green, red[, alpha]);
        the file's own dtype (``uint8``, ``uint16``, ``float32``).

    Raises
    ------
    ImageFileError
        The file does not exist, is not a regular file (a FIFO, a device, a
        folder), is empty, too large, holds several images, has more than
        ``max_pixels`` pixels or is not an image OpenCV can decode.
    InputError
        ``max_pixels`` is not a positive integer.

    Examples
    --------
    >>> import os, tempfile
    >>> import cv2, numpy as np
    >>> from abff_vtk.io import read_image
    >>> path = os.path.join(tempfile.mkdtemp(), "grey16.png")
    >>> cv2.imwrite(path, np.full((4, 5), 40000, np.uint16))
    True
    >>> image = read_image(path)
    >>> image.shape, image.dtype.name, int(image.max())
    ((4, 5), 'uint16', 40000)
    >>> try:
    ...     read_image(path, max_pixels=10)
    ... except Exception as exc:
    ...     print(str(exc).split("grey16.png' ")[1].split(",")[0])
    is 5 x 4 = 20 pixels (from its header)
    """
    import cv2  # OpenCV takes about 0.1 s to import: only when a picture is read

    limit = _limit(max_pixels, "max_pixels")
    name = _file_name(path, "image file")
    if os.path.isdir(name):
        raise ImageFileError(
            f"{name!r} is a folder, not an image: pass an image file, or a volume "
            "(DICOM folders are read with --slice AXIS:INDEX)"
        )
    info = check_input_file(name, error=ImageFileError, what="image file")
    if info.st_size == 0:
        raise ImageFileError(f"image file {name!r} is empty")
    header = _image_header(name, info.st_size)
    if header is not None:
        if header.rows * header.cols > limit:
            raise too_many_pixels(
                header.rows, header.cols, repr(name), limit, " (from its header)"
            )
        pages = header.pages
        if pages == 0 and hasattr(cv2, "imcount"):  # GIF: OpenCV counts the frames
            try:
                pages = int(cv2.imcount(name))
            except cv2.error:
                pages = 1
        if pages > 1:
            raise _many_images(name, header._replace(pages=pages))
    try:
        data = np.fromfile(name, dtype=np.uint8)
    except OSError as exc:
        raise ImageFileError(f"cannot read image file {name!r}: {exc}") from exc
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. a header claiming more pixels than OpenCV allows
        raise ImageFileError(
            f"OpenCV refuses to decode {name!r} ({str(exc).strip().splitlines()[-1]}); "
            "check the file, or convert it to PNG"
        ) from exc
    if image is None or image.size == 0:
        raise ImageFileError(
            f"{name!r} is not an image OpenCV can read (PNG, JPEG, TIFF, BMP, ...): "
            "check the file, or convert it to PNG"
        )
    if image.shape[0] * image.shape[1] > limit:
        raise too_many_pixels(image.shape[0], image.shape[1], repr(name), limit, "")
    return image
