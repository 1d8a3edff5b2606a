"""Options of a batch: the size limits, the checks of fit and extraction options, their fingerprint."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
from collections.abc import Mapping
from typing import Any

from ..extraction import extract_contours
from ..fitting import fit
from ..fitting.options import AutoSize, check_fit_options, fit_arguments, parse_size
from ..fitting.pictures import DEFAULT_TOLERANCE_PX, check_tolerance_px
from ..io import MAX_PIXELS
from .results import BatchOptionError

__all__ = [
    "DEFAULT_MAX_POINTS",
    "DEFAULT_MAX_PIXELS",
]


#: Contours with more points are refused before fitting.  A fit costs about
#: 80 microseconds and 1 kB per point (1e6 points: 83 s and 0.9 GB measured on
#: one core), so the default keeps a single fit under about 10 s.
DEFAULT_MAX_POINTS = 100_000


#: Pictures with more pixels are refused before extraction, which needs about
#: 36 bytes per pixel (a 10000 x 10000 mask: 3.5 GB and 11 s measured); the
#: default keeps one worker under about 1 GB.
DEFAULT_MAX_PIXELS = MAX_PIXELS


def _fingerprint(
    fit_options: Mapping[str, Any],
    extraction: Mapping[str, Any],
    pictures: Mapping[str, Any] | None = None,
) -> str:
    """The options' fingerprint that ``resume`` compares (16 hex digits).

    ``pictures`` holds what only the contours of pictures depend on (their
    fidelity tolerance, the version of their defaults); without it, the
    fingerprint is the one of the versions before pictures had defaults of
    their own (that of points files).
    """
    content = {
        "fit": {k: repr(v) for k, v in sorted(fit_options.items())},
        "extraction": {k: repr(v) for k, v in sorted(extraction.items())},
    }
    if pictures is not None:
        content["pictures"] = {k: repr(v) for k, v in sorted(pictures.items())}
    text = json.dumps(content, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


#: Fit options of the contours of pictures only (not keywords of :func:`fit`).
_PICTURE_PARAMETERS = ("tolerance_px",)

#: Part of the fingerprint of pictures: changed when their defaults change, so that
#: ``resume`` does not keep curves made with other defaults.
_PICTURE_DEFAULTS = "size auto from 17 to pixel_max_size, simplified further: 1"


_FIT_PARAMETERS = tuple(
    p for p in inspect.signature(fit).parameters if p not in ("points", "metadata")
)

#: The options of one method, or of the size search, given one by one (as the
#: command line gives them): :func:`abff_vtk.fitting.options.fit_arguments`
#: builds the method's option object from them.
_FIELD_PARAMETERS = tuple(
    p for p in inspect.signature(fit_arguments).parameters
    if p not in _FIT_PARAMETERS and p != "metadata"
)  # fmt: skip


_EXTRACT_PARAMETERS = tuple(
    p
    for p in inspect.signature(extract_contours).parameters
    if p not in ("image", "source", "side")  # a volume's side is decided per volume
)


def _check_fit_options(
    options: Mapping[str, Any] | None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The batch's fit options: as given (for the fingerprint), and as :func:`fit`'s keywords.

    ``options`` holds :func:`fit`'s keywords (``method``, ``order``, ``size``,
    ``options``, ``margin``, ``measure``, ``check_outline``) and/or the
    options of the method or of the size search one by one (``strategy``,
    ``seed``, ``omega1``, ``tolerance``, ``max_size`` ...), not both ways for
    the same thing.  ``tolerance_px``, the fidelity tolerance of the contours
    of pictures (see :func:`_picture_options`), is kept in the first dict
    only.  The values are checked before any item runs.
    """
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"fit_options must be a mapping, got {type(options).__name__}"
        ) from None
    tolerance_px = options.pop("tolerance_px", None)
    accepted = (*_FIT_PARAMETERS, *_FIELD_PARAMETERS, *_PICTURE_PARAMETERS)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise BatchOptionError(
            f"unknown fit option(s) {', '.join(unknown)}; fit accepts {', '.join(accepted)}"
        )
    fields = sorted(set(options) & set(_FIELD_PARAMETERS))
    searched = sorted(set(fields) & {"tolerance", "max_size"})
    if "options" in options and set(fields) - {"tolerance", "max_size"}:
        raise BatchOptionError(
            f"fit options: give the method's settings either as options=... or one by one "
            f"({', '.join(sorted(set(fields) - set(searched)))}), not both"
        )
    if isinstance(options.get("size"), AutoSize) and searched:
        raise BatchOptionError(
            f"fit options: give the size search either as size=AutoSize(...) or one by one "
            f"({', '.join(searched)}), not both"
        )
    if fields:  # refuses bad values before any item runs
        given = {k: v for k, v in options.items() if k != "options"}
        arguments = fit_arguments(**given)
        if "options" in options:
            arguments = check_fit_options(**{**arguments, "options": options["options"]})
    else:
        arguments = check_fit_options(**options)
    del arguments["metadata"]  # each item's own
    if "size" in options:
        size = parse_size(options["size"])
        # "auto" stays the text it was (the fingerprint of a batch is that of its options as given)
        options["size"] = (
            "auto" if isinstance(options["size"], str) and isinstance(size, AutoSize) else size
        )
    if tolerance_px is not None:
        options["tolerance_px"] = check_tolerance_px(tolerance_px)
    return options, arguments


def _picture_options(given: Mapping[str, Any], arguments: Mapping[str, Any]) -> dict[str, Any]:
    """The keywords of :func:`~abff_vtk.fitting.pictures.fit_picture_contour` for the batch's pictures.

    The contours of images, image arrays and volume slices are fitted as
    ``abff-vtk fit IMAGE`` fits them: ``size``, ``tolerance``, ``max_size``
    and ``min_size`` as given (``None``: the picture's defaults, size
    ``"auto"`` from 17 up to :func:`~abff_vtk.fitting.sizing.pixel_max_size`
    of the contour with an RMS tolerance of half ``tolerance_px`` pixels);
    ``tolerance_px`` as given, else
    :data:`~abff_vtk.fitting.pictures.DEFAULT_TOLERANCE_PX`; the method's
    settings one by one from ``arguments`` (the checked keywords of
    :func:`fit`: its option object becomes its fields).
    """
    picture = {
        name: arguments[name] for name in ("method", "order", "margin", "measure", "check_outline")
    }
    options = arguments.get("options")
    if options is not None:
        picture.update({f.name: getattr(options, f.name) for f in dataclasses.fields(options)})
    fit_arguments(**picture)  # the option object's fields are keywords of fit_arguments
    picture.update(
        tolerance_px=given.get("tolerance_px", DEFAULT_TOLERANCE_PX),
        **{name: given.get(name) for name in ("size", "tolerance", "max_size", "min_size")},
    )
    return picture


def _check_extraction_options(options: Mapping[str, Any] | None) -> tuple[dict[str, Any], Any]:
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"extraction_options must be a mapping, got {type(options).__name__}"
        ) from None
    single = options.pop("slice", None)
    unknown = sorted(set(options) - set(_EXTRACT_PARAMETERS))
    if unknown:
        raise BatchOptionError(
            f"unknown extraction option(s) {', '.join(unknown)}; "
            f"extraction accepts {', '.join(_EXTRACT_PARAMETERS)}"
        )
    return options, single
