"""Command-line options of contour extraction: argparse arguments -> keyword arguments."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from typing import Any

from ..errors import InputError
from ..io.volumes import parse_slice
from .contours import DEFAULT_MIN_AREA_FRACTION, DEFAULT_MIN_AREA_PIXELS
from .outline import MAX_MASK_SMOOTHING, MAX_NUM_POINTS, _check_num_points, _check_spacing
from .simplify import DEFAULT_MIN_WIDTH, MAX_MIN_WIDTH

__all__ = ["add_extraction_arguments", "extraction_options"]


def _float_pair(text: str, *, positive: bool, allow_single: bool) -> tuple[float, float]:
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if len(parts) == 1 and allow_single:
        parts = parts * 2
    if len(parts) != 2:
        wanted = "SX[,SY]" if allow_single else "X,Y"
        raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values) or (positive and min(values) <= 0):
        raise argparse.ArgumentTypeError(
            f"expected {'positive ' if positive else ''}finite numbers, got {text!r}"
        )
    return values  # type: ignore[return-value]


def _spacing_arg(text: str) -> tuple[float, float]:
    return _float_pair(text, positive=True, allow_single=True)


def _origin_arg(text: str) -> tuple[float, float]:
    return _float_pair(text, positive=False, allow_single=False)


def _slice_arg(text: str) -> tuple[str, int]:
    try:
        return parse_slice(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _num_points_arg(text: str) -> int:
    try:
        return _check_num_points(int(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"expected an integer from 3 to {MAX_NUM_POINTS}, got {text!r}"
        ) from None


def _resample_spacing_arg(text: str) -> float:
    try:
        return _check_spacing(float(text))
    except (ValueError, InputError):
        raise argparse.ArgumentTypeError(
            f"expected a positive finite number, got {text!r}"
        ) from None


def _mask_smoothing_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_MASK_SMOOTHING:
        raise argparse.ArgumentTypeError(
            f"expected an integer from 0 to {MAX_MASK_SMOOTHING} (passes), got {text!r}"
        )
    return value


def _min_area_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _min_width_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 <= value <= MAX_MIN_WIDTH):
        raise argparse.ArgumentTypeError(
            f"expected a number of pixels from 0 to {MAX_MIN_WIDTH:g}, got {text!r}"
        )
    return value


def _level_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _channel_arg(text: str) -> int | str:
    return int(text) if text.strip().isdigit() else text.strip().lower()


def add_extraction_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the contour-extraction options to a command-line parser.

    The options map one to one onto the keyword arguments of
    :func:`contours_from_file`; turn the parsed namespace into those with
    :func:`extraction_options`.

    Examples
    --------
    >>> import argparse
    >>> from abff_vtk.extraction import add_extraction_arguments, extraction_options
    >>> parser = argparse.ArgumentParser()
    >>> add_extraction_arguments(parser)
    >>> args = parser.parse_args(["--level", "100", "--all-contours", "--slice", "z:4"])
    >>> options = extraction_options(args)
    >>> options["level"], options["contours"], options["slice"]
    (100.0, 'all', ('z', 4))
    """
    group = parser.add_argument_group("contour extraction (images and volume slices)")
    group.add_argument(
        "--level",
        type=_level_arg,
        default=None,
        help="threshold / iso-level in image units; foreground is above it "
        "(default: Otsu's threshold, or half-way for a binary mask)",
    )
    group.add_argument(
        "--invert",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="--invert: the foreground is below the level (dark objects on a light "
        "background); --no-invert: above it; default: the side that leaves most of the "
        "image border as background",
    )
    group.add_argument(
        "--channel",
        type=_channel_arg,
        default=None,
        help="colour images: gray (default), red, green, blue, alpha, or an "
        "index in OpenCV's B,G,R,A order",
    )
    group.add_argument(
        "--label", type=int, default=None, help="label images: extract the boundary of this label"
    )
    group.add_argument(
        "--all-contours", action="store_true", help="keep every outer contour, not only the largest"
    )
    group.add_argument(
        "--min-area",
        type=_min_area_arg,
        default=None,
        help="drop contours enclosing less area (pixels^2, or world units^2); default: the "
        f"larger of {DEFAULT_MIN_AREA_PIXELS:g} px^2 and {DEFAULT_MIN_AREA_FRACTION:g} of the "
        "largest contour's area; 0 keeps every contour",
    )
    group.add_argument("--no-holes", action="store_true", help="drop the boundaries of holes")
    group.add_argument(
        "--min-width",
        type=_min_width_arg,
        default=None,
        metavar="PX",
        help="remove parts and gaps at most this many pixels wide before tracing (one-pixel "
        f"necks, spurs, cracks; default {DEFAULT_MIN_WIDTH:g}, or twice --tolerance-px when "
        "fitting; 0 traces the picture as it is)",
    )
    sampling = group.add_mutually_exclusive_group()
    sampling.add_argument(
        "--num-points",
        type=_num_points_arg,
        default=None,
        help=f"resample each contour to N points (uniform in arc length; 3..{MAX_NUM_POINTS})",
    )
    sampling.add_argument(
        "--spacing",
        type=_resample_spacing_arg,
        default=None,
        help=f"resample each contour to points this far apart (at most {MAX_NUM_POINTS} points)",
    )
    group.add_argument(
        "--mask-smoothing",
        type=_mask_smoothing_arg,
        default=20,
        help=f"Taubin smoothing passes for binary-mask staircases (0: none; at most "
        f"{MAX_MASK_SMOOTHING})",
    )
    group.add_argument(
        "--pixel-spacing",
        type=_spacing_arg,
        default=None,
        metavar="SX[,SY]",
        help="images: world size of a pixel; output in world coordinates",
    )
    group.add_argument(
        "--origin",
        type=_origin_arg,
        default=None,
        metavar="OX,OY",
        help="images: world position of the centre of pixel (0, 0)",
    )
    group.add_argument(
        "--slice",
        type=_slice_arg,
        default=None,
        metavar="AXIS:INDEX",
        help="volumes: the slice to extract, e.g. z:31",
    )


def extraction_options(args: argparse.Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """Turn parsed extraction options into keyword arguments of :func:`contours_from_file`.

    Examples
    --------
    >>> from abff_vtk.extraction import extraction_options
    >>> extraction_options({"no_holes": True, "num_points": 50})["holes"]
    False
    """
    values = dict(args) if isinstance(args, Mapping) else vars(args)
    return {
        "level": values.get("level"),
        "invert": None if values.get("invert") is None else bool(values["invert"]),
        "channel": values.get("channel"),
        "label": values.get("label"),
        "contours": "all" if values.get("all_contours") else "largest",
        "min_area": None if values.get("min_area") is None else float(values["min_area"]),
        "holes": not values.get("no_holes", False),
        "num_points": values.get("num_points"),
        "spacing": values.get("spacing"),
        "mask_smoothing": int(values.get("mask_smoothing", 20)),
        "pixel_spacing": values.get("pixel_spacing"),
        "origin": values.get("origin"),
        "slice": values.get("slice"),
        "min_width": _min_width(values),
    }


def _min_width(values: Mapping[str, Any]) -> float:
    """``--min-width``, else twice ``--tolerance-px`` (the fit's), else the default."""
    if values.get("min_width") is not None:
        return float(values["min_width"])
    if values.get("tolerance_px") is not None:
        return 2.0 * float(values["tolerance_px"])
    return DEFAULT_MIN_WIDTH
