"""Options of a batch: the size limits, the checks of fit and extraction options, their fingerprint."""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Mapping
from typing import Any

from ..extraction import extract_contours
from ..fitting import fit
from ..fitting.api import check_fit_options, parse_size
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


_EXTRACT_PARAMETERS = tuple(
    p for p in inspect.signature(extract_contours).parameters if p not in ("image", "source")
)


def _check_fit_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    try:
        options = dict(options or {})
    except (TypeError, ValueError):
        raise BatchOptionError(
            f"fit_options must be a mapping, got {type(options).__name__}"
        ) from None
    unknown = sorted(set(options) - set(_FIT_PARAMETERS))
    if unknown:
        raise BatchOptionError(
            f"unknown fit option(s) {', '.join(unknown)}; fit accepts {', '.join(_FIT_PARAMETERS)}"
        )
    check_fit_options(**options)  # refuses bad values before any item runs
    if "size" in options:
        options["size"] = parse_size(options["size"])
    return options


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
