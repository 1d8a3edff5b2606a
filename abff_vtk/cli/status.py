"""Exit statuses of ``abff-vtk`` and the usage error that gives status 2."""

from __future__ import annotations

__all__ = ["EXIT_ERROR", "EXIT_USAGE", "EXIT_BRANCHES"]

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_BRANCHES = 3


class _UsageError(Exception):
    """A combination of arguments that argparse cannot refuse by itself (exit status 2)."""
