"""The command line's spelling of the library's option names in the messages it prints.

Errors and notes come from the library, which names its keywords as Python
does (``max_size must be at least 5``, ``or use size='auto'``); on the
command line the same option is ``--max-size``.  :func:`cli_words` rewrites
those names, and only those: a keyword that opens a message ("tolerance must
be ...") and the spellings ``size='auto'`` and ``raise max_size``, so that prose
such as "the tolerance 0.5 px allows 1 px" is left alone.
"""

from __future__ import annotations

import re

__all__ = ["cli_words"]

#: The keywords of :func:`abff_vtk.fit` and the picture fits that ``abff-vtk fit`` takes
#: as options, with their flags.
FLAGS = {
    "method": "--method",
    "order": "--order",
    "size": "--size",
    "tolerance": "--tolerance",
    "tolerance_px": "--tolerance-px",
    "max_size": "--max-size",
    "strategy": "--strategy",
    "start": "--start",
    "omega1": "--omega1",
    "omega2": "--omega2",
    "seed": "--seed",
    "min_area": "--min-area",
    "min_width": "--min-width",
    "num_points": "--num-points",
    "spacing": "--spacing",
    "mask_smoothing": "--mask-smoothing",
    "pixel_spacing": "--pixel-spacing",
    "level": "--level",
    "channel": "--channel",
    "label": "--label",
}

_OPENING = re.compile(r"^(" + "|".join(sorted(FLAGS, key=len, reverse=True)) + r")\b(?= must| is )")
_AUTO = re.compile(r"\bsize='auto'")
_RAISE = re.compile(r"\braise max_size\b")


def cli_words(text: str) -> str:
    """``text`` with the library's option names as ``abff-vtk fit`` spells them.

    Examples
    --------
    >>> from abff_vtk.cli.words import cli_words
    >>> cli_words("max_size must be at least 5, got 3; it is the largest grid side size='auto' tries")
    '--max-size must be at least 5, got 3; it is the largest grid side --size auto tries'
    >>> cli_words("no grid up to 33 x 33 fits; raise max_size")
    'no grid up to 33 x 33 fits; raise --max-size'
    >>> cli_words("the tolerance 0.5 px allows 1 px")
    'the tolerance 0.5 px allows 1 px'
    """
    text = _OPENING.sub(lambda m: FLAGS[m.group(1)], text)
    text = _AUTO.sub("--size auto", text)
    return _RAISE.sub("raise --max-size", text)
