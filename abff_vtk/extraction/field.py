"""The scalar field of a picture and its level: channel or grey plane, label mask, Otsu level."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ExtractionError, InputError
from ..io.arguments import _fmt

_CHANNEL_NAMES = {
    "b": 0, "blue": 0, "g": 1, "green": 1, "r": 2, "red": 2, "a": 3, "alpha": 3,
}  # fmt: skip

_GREY_NAMES = ("gray", "grey")


def _channel_index(channel: int | str, channels: int, source: str) -> int | None:
    """Index into the channel axis, or None for the grey conversion."""
    if isinstance(channel, str):
        key = channel.strip().lower()
        if key in _GREY_NAMES:
            return None
        if key.isdigit():
            channel = int(key)
        elif channels == 2 and key in ("a", "alpha"):
            return 1
        elif channels == 2 and key in ("l", "luminance"):
            return 0
        elif key in _CHANNEL_NAMES and _CHANNEL_NAMES[key] < channels:
            return _CHANNEL_NAMES[key]
        else:
            names = (
                "gray, alpha"
                if channels == 2
                else "gray, blue, green, red" + (", alpha" if channels == 4 else "")
            )
            raise InputError(
                f"{source} has {channels} channels; channel {channel!r} is not one of "
                f"{names} or an index 0..{channels - 1}"
            )
    if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)):
        raise InputError(f"channel must be a name or an integer index, got {channel!r}")
    if not 0 <= int(channel) < channels:
        raise InputError(
            f"channel index {channel} is out of range for {source}, which has {channels} "
            f"channels (0..{channels - 1}, in OpenCV's blue, green, red, alpha order)"
        )
    return int(channel)


def _select_plane(image: np.ndarray, channel: int | str | None, source: str) -> np.ndarray:
    """The 2-D plane to work on (a channel or the grey conversion)."""
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        grey = (
            channel is None
            or channel == 0
            or (isinstance(channel, str) and channel.strip().lower() in (*_GREY_NAMES, "0"))
        )
        if not grey:
            raise InputError(
                f"{source} is a single-channel (grey) image, so channel {channel!r} does not "
                "apply: drop the channel option"
            )
        return image
    channels = image.shape[2]
    index = None if channel is None else _channel_index(channel, channels, source)
    if index is not None:
        return image[:, :, index]
    if channels == 2:  # grey + alpha
        return image[:, :, 0]
    # ITU-R BT.601 luma, the weights of cv2.COLOR_BGR2GRAY, in float64 so that
    # no sub-level precision is lost to rounding; alpha is ignored.
    bgr = image[:, :, :3].astype(float)
    return bgr @ np.array([0.114, 0.587, 0.299])


def _otsu_level(plane: np.ndarray) -> float:
    """Otsu's threshold: the foreground is ``plane > level``."""
    if plane.dtype in (np.uint8, np.uint16):
        maxval = 255 if plane.dtype == np.uint8 else 65535
        level, _ = cv2.threshold(
            np.ascontiguousarray(plane), 0, maxval, cv2.THRESH_BINARY | cv2.THRESH_OTSU
        )
        return float(level)
    values = plane.astype(float)
    vmin, vmax = float(values.min()), float(values.max())
    scale = (vmax - vmin) / 65535.0
    quantised = np.round((values - vmin) / scale).astype(np.uint16)
    level, _ = cv2.threshold(quantised, 0, 65535, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    return vmin + (float(level) + 0.5) * scale


#: A picture with at least this fraction of its pixels at its smallest or largest value is
#: a mask drawn anti-aliased (only edge pixels in between): its default level is half-way.
ANTI_ALIASED_FRACTION = 0.9

#: With ``invert=None`` the foreground is below the level when more than this fraction of
#: the image border lies above it (the border is taken to be background).
BORDER_FOREGROUND_FRACTION = 0.5


@dataclass(frozen=True)
class _Field:
    values: np.ndarray  # float64, foreground is values > level
    level: float
    binary: bool
    reported_level: float
    foreground: str = "above"  # the side of reported_level taken as foreground
    from_border: bool = False  # True when the side was chosen from the image border
    anti_aliased: bool = False  # a mask drawn anti-aliased (see ANTI_ALIASED_FRACTION)


def _border(plane: np.ndarray) -> np.ndarray:
    """The pixels of the image's outermost rows and columns (each once)."""
    if min(plane.shape) <= 2:
        return plane.ravel()
    return np.concatenate([plane[0], plane[-1], plane[1:-1, 0], plane[1:-1, -1]])


def _dark_objects(plane: np.ndarray, level: float) -> bool:
    """True when most of the image border lies above ``level``: then the objects are dark."""
    border = _border(plane)
    return bool(np.count_nonzero(border > level) > BORDER_FOREGROUND_FRACTION * border.size)


#: Largest number of voxels :func:`volume_side` reads (a regular subsample beyond it).
VOLUME_SIDE_SAMPLES = 1 << 22


@dataclass(frozen=True)
class VolumeSide:
    """The level and the foreground side of a whole volume, decided once for all its slices.

    Attributes
    ----------
    level : float
        The iso-level: as given, else half-way for a two-valued (or
        anti-aliased) volume, else Otsu's threshold of the volume.
    invert : bool
        The objects lie below the level.
    from_border : bool
        ``invert`` was decided from the volume's six faces (not given).
    """

    level: float
    invert: bool
    from_border: bool


def _faces(values: np.ndarray, step: int) -> np.ndarray:
    """The voxels of a ``[z, y, x]`` array's six faces, every ``step``-th along each face."""
    s = step
    return np.concatenate([
        np.asarray(values[0, ::s, ::s]).ravel(), np.asarray(values[-1, ::s, ::s]).ravel(),
        np.asarray(values[::s, 0, ::s]).ravel(), np.asarray(values[::s, -1, ::s]).ravel(),
        np.asarray(values[::s, ::s, 0]).ravel(), np.asarray(values[::s, ::s, -1]).ravel(),
    ])  # fmt: skip


def volume_side(
    values: np.ndarray, *, level: float | None = None, invert: bool | None = None
) -> VolumeSide:
    """Decide the level and the foreground side once for a whole ``[z, y, x]`` volume.

    Deciding them slice by slice lets them change from one slice to the next:
    an object that touches one slice's border makes that slice's border
    foreground, so its polarity flips and the background is traced.  Here the
    level is Otsu's threshold of the volume (half-way for a two-valued or
    anti-aliased one) and the objects are dark when most of the volume's six
    faces lie above it, as :func:`~abff_vtk.extraction.extract_contours` decides
    for a picture from its border.  At most :data:`VOLUME_SIDE_SAMPLES` voxels
    are read (a regular subsample; a memory-mapped volume is not read whole).

    Raises
    ------
    ExtractionError
        The volume is constant.
    InputError
        It holds NaN or infinite values, or is not real.

    Examples
    --------
    >>> import numpy as np
    >>> from abff_vtk.extraction.field import volume_side
    >>> z, y, x = np.mgrid[0:20, 0:20, 0:20]
    >>> ball = (np.hypot(np.hypot(x - 10, y - 10), z - 10) < 6).astype(np.uint8)
    >>> volume_side(ball)
    VolumeSide(level=0.5, invert=False, from_border=True)
    >>> volume_side(1 - ball).invert  # a dark ball in a light volume
    True
    """
    if values.ndim != 3 or min(values.shape) < 1:
        raise InputError(f"a volume must be a non-empty [z, y, x] array, got shape {values.shape}")
    if values.dtype == bool:
        values = values.view(np.uint8)
    if not np.issubdtype(values.dtype, np.number) or np.issubdtype(
        values.dtype, np.complexfloating
    ):
        raise InputError(f"the volume must hold real numbers, got dtype {values.dtype}")
    step = max(1, math.ceil((values.size / VOLUME_SIDE_SAMPLES) ** (1.0 / 3.0)))
    sample = np.ascontiguousarray(values[::step, ::step, ::step]).reshape(1, -1)
    if np.issubdtype(sample.dtype, np.floating) and not np.all(np.isfinite(sample)):
        raise InputError("the volume contains NaN or infinite values: replace them first")
    vmin, vmax = float(sample.min()), float(sample.max())
    if vmin == vmax:
        raise ExtractionError(
            f"the volume is constant (every voxel read is {_fmt(vmin)}), so it has no contour"
        )
    if level is None:
        extreme = np.count_nonzero((sample == vmin) | (sample == vmax))
        two_valued = extreme >= ANTI_ALIASED_FRACTION * sample.size
        level = 0.5 * (vmin + vmax) if two_valued else _otsu_level(sample)
    level = float(level)
    if not math.isfinite(level):
        raise InputError(f"level must be a finite number, got {level!r}")
    from_border = invert is None
    if from_border:
        faces = _faces(values, step)
        invert = bool(np.count_nonzero(faces > level) > BORDER_FOREGROUND_FRACTION * faces.size)
    return VolumeSide(level, bool(invert), from_border)


def _prepare_field(
    image: np.ndarray,
    *,
    level: float | None,
    channel: int | str | None,
    label: int | None,
    invert: bool | None,
    source: str,
    side: VolumeSide | None = None,
) -> _Field:
    """The field whose super-level set is the foreground.

    ``invert=None`` decides the side from the picture: the foreground is above
    the level unless most of the image border lies above it (dark objects on a
    light background); ``True`` takes the pixels below, ``False`` those above.
    ``side``, for a slice of a volume (without a label), gives the level and
    the side decided for the whole volume (:func:`volume_side`) instead.
    """
    if side is not None and label is None:
        level, invert = side.level, side.invert
    plane = _select_plane(image, channel, source)
    if plane.dtype == bool:
        plane = plane.astype(np.uint8)
    if not np.issubdtype(plane.dtype, np.number) or np.issubdtype(plane.dtype, np.complexfloating):
        raise InputError(f"{source} must hold real numbers, got dtype {plane.dtype}")
    if np.issubdtype(plane.dtype, np.floating) and not np.all(np.isfinite(plane)):
        raise InputError(f"{source} contains NaN or infinite values: replace them first")

    if label is not None:
        if image.ndim == 3 and image.shape[2] > 1 and channel is None:
            raise InputError(
                f"{source} has {image.shape[2]} channels; a label image must be single-channel: "
                "choose the channel that holds the labels with --channel"
            )
        if level is not None:
            raise InputError("give either a label or a level, not both")
        if np.issubdtype(plane.dtype, np.floating) and float(label) != int(label):
            raise InputError(f"label must be an integer, got {label!r}")
        mask = plane == label
        if not mask.any():
            present = np.unique(plane)
            shown = ", ".join(_fmt(float(v)) for v in present[:20])
            more = ", ..." if present.size > 20 else ""
            raise ExtractionError(
                f"label {label} does not occur in {source}; labels present: {shown}{more}: "
                "choose one of them with --label"
            )
        if mask.all():
            raise ExtractionError(
                f"every pixel of {source} has label {label}, so it has no boundary: "
                "choose another --label"
            )
        if invert:
            mask = ~mask
        return _Field(
            mask.astype(float), 0.5, True, float(label), "below" if invert else "above", False
        )

    vmin, vmax = plane.min(), plane.max()
    if vmin == vmax:
        raise ExtractionError(
            f"{source} is constant (every pixel is {_fmt(float(vmin))}), so it has no "
            "contour: check the file, or choose another --channel"
        )
    extreme = np.count_nonzero((plane == vmin) | (plane == vmax))
    binary = extreme == plane.size
    anti_aliased = not binary and extreme >= ANTI_ALIASED_FRACTION * plane.size
    vmin, vmax = float(vmin), float(vmax)
    if level is None:
        # a mask, or a mask drawn anti-aliased (its edge pixels in between): half-way, the
        # half-coverage boundary; any other picture: Otsu's threshold
        two_valued = binary or anti_aliased
        used = 0.5 * (vmin + vmax) if two_valued else _otsu_level(plane)
    else:
        used = float(level)
        if not math.isfinite(used):
            raise InputError(f"level must be a finite number, got {level!r}")
    from_border = invert is None
    if from_border:  # (a level below every pixel keeps "above", for its message)
        invert = used >= vmin and _dark_objects(plane, used)
    elif side is not None and label is None:
        from_border = side.from_border  # decided from the volume's border
    side, change = ("below", "raise") if invert else ("above", "lower")
    if (not invert and used >= vmax) or (invert and used <= vmin):
        raise ExtractionError(
            f"no pixel of {source} is {side} the level {_fmt(used)} (values "
            f"{_fmt(vmin)}..{_fmt(vmax)}), so there is no contour: {change} --level, "
            "or leave it out for Otsu's threshold"
            + ("" if invert else ", or use --invert for dark objects on a light background")
        )
    if (not invert and used < vmin) or (invert and used > vmax):
        raise ExtractionError(
            f"every pixel of {source} is {side} the level {_fmt(used)} (values "
            f"{_fmt(vmin)}..{_fmt(vmax)}), so the only boundary is the image frame: "
            f"{'lower' if invert else 'raise'} --level"
        )
    foreground = "below" if invert else "above"
    if binary:
        fore = plane < used if invert else plane > used
        return _Field(fore.astype(float), 0.5, True, used, foreground, from_border)
    values = plane.astype(float)
    threshold = used
    if invert:
        values, threshold = -values, -used
    return _Field(values, threshold, False, used, foreground, from_border, anti_aliased)
