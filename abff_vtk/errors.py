"""Exception types of abff-vtk.

Every error the toolkit raises on purpose derives from :class:`AbffError`, so a
caller can catch the whole family with one ``except`` clause.  The specific
subclasses also derive from the matching built-in type (``ValueError``,
``OSError``) so that generic code keeps working.
"""

from __future__ import annotations

__all__ = [
    "AbffError",
    "InputError",
    "CurveFormatError",
    "FitError",
    "ExtractionError",
    "PointsFileError",
    "ImageFileError",
    "OutputFileError",
    "MissingFolderError",
]


class AbffError(Exception):
    """Base class of all errors raised by abff-vtk."""


class InputError(AbffError, ValueError):
    """Invalid input values: points, options, sizes, orders."""


class CurveFormatError(AbffError, ValueError):
    """A curve JSON document is malformed or inconsistent."""


class PointsFileError(AbffError, OSError):
    """A point file cannot be read or does not hold an (N, 2) point list."""


class ImageFileError(AbffError, OSError):
    """An image or volume file cannot be read, or does not hold a usable picture."""


class OutputFileError(AbffError, OSError):
    """An output cannot be written safely: it is an input, not a regular file, or its folder
    is missing, read-only or full."""


class MissingFolderError(OutputFileError, FileNotFoundError):
    """The folder of an output does not exist.

    Also a :class:`FileNotFoundError`, which is what writers raised before
    :class:`OutputFileError` existed, so callers that caught that
    keep working.
    """


class FitError(AbffError, RuntimeError):
    """A fit could not produce a valid curve."""


class ExtractionError(AbffError, ValueError):
    """No usable contour could be extracted from an image or a volume slice."""
