"""Options of a batch: the size limits, the checks of fit and extraction options, their fingerprint."""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Mapping
from typing import Any

from ..extraction import extract_contours
from ..fitting import fit
from ..fitting.options import AutoSize, check_fit_options, fit_arguments, parse_size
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


def _fingerprint(fit_options: Mapping[str, Any], extraction: Mapping[str, Any]) -> str:
    text = json.dumps(
        {
            "fit": {k: repr(v) for k, v in sorted(fit_options.items())},
            "extraction": {k: repr(v) for k, v in sorted(extraction.items())},
        },
        sort_keys=True,
    )
    return hashlib.sha1(text.encode()).hexdigest()[:16]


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
    p for p in inspect.signature(extract_contours).parameters if p not in ("image", "source")
)


def _check_fit_options(
    options: Mapping[str, Any] | None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The batch's fit options: as given (for the fingerprint), and as :func:`fit`'s keywords.

    ``options`` holds :func:`fit`'s keywords (``method``, ``order``, ``size``,
    ``options``, ``margin``, ``measure``, ``check_outline``) and/or the
    options of the method or of the size search one by one (``strategy``,
    ``seed``, ``omega1``, ``tolerance``, ``max_size`` ...), not both ways for
    the same thing.  The values are checked before any item runs.
    """
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"fit_options must be a mapping, got {type(options).__name__}"
        ) from None
    accepted = (*_FIT_PARAMETERS, *_FIELD_PARAMETERS)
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
    return options, arguments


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
