"""What the commands print about their work: the one-line extraction report and the per-curve fit summary."""

from __future__ import annotations

from .words import cli_words


def _report_extraction(path: str, result, *, quiet: bool = False) -> None:
    """One line: what was kept, dropped below the minimum area, and skipped.

    With ``quiet`` (``--json``, whose standard output is the JSON alone) the line goes to
    standard error, so that nothing is dropped without a word.
    """
    import sys

    unit = "px^2" if result.coordinates == "pixel" else "units^2"
    holes = sum(c.is_hole for c in result)
    line = (
        f"{path}: {len(result) - holes} outline(s) and {holes} hole(s) kept; "
        f"{result.dropped} below the minimum area {result.min_area:.6g} {unit} dropped "
        "(--min-area sets it)"
    )
    if result.skipped:
        line += f"; {len(result.skipped)} unusable skipped, the first: {result.skipped[0].reason}"
    width = getattr(result, "min_width", 0.0)
    if width:
        line += f"; parts and gaps up to {width:g} px wide removed (--min-width sets it)"
    stream = sys.stderr if quiet else sys.stdout
    print(line + "; " + _foreground(result), file=stream)
    for note in getattr(result, "notes", ()):
        print(f"note: {note}", file=stream)


def _foreground(result) -> str:
    """Which side of the level was taken as the objects, and how it was chosen."""
    dark = result.foreground == "below"
    side = f"foreground {'below' if dark else 'above'} the level {result.level:.6g}"
    if not result.foreground_from_border:
        return side
    other = "--no-invert" if dark else "--invert"
    border = "light" if dark else "dark"
    return (
        f"{side} (the {getattr(result, 'border_of', 'image')} border is {border}, so taken as "
        f"background; {other} for the other side)"
    )


def _summary(label: str, npts: int, report) -> dict:
    b = report.branches
    e = report.error
    return {
        "contour": label,
        "points": npts,
        "G": e.G if e else None,
        "rms": e.rms if e else None,
        "max": e.max if e else None,
        "branches": b.count if b else None,
        "expected": b.expected if b else None,
        "additional": b.additional if b else None,
        "certified": b.certified if b else None,
        "size": list(report.size),
        "gradient_spread": (
            None if report.gradient_spread is None else list(report.gradient_spread)
        ),
        "notes": list(report.notes),
    }


def _print_summary(s: dict) -> None:
    cert = "certified" if s["certified"] else "sampled"
    g = "n/a" if s["G"] is None else f"{s['G']:.6g}"
    rms = "n/a" if s["rms"] is None else f"{s['rms']:.6g}"
    print(
        f"{s['contour']}: {s['points']} points, G={g}, RMS={rms}, branches={s['branches']} "
        f"(expected {s['expected']}, additional {s['additional']}, {cert}), "
        f"grid {s['size'][0]}x{s['size'][1]}"
    )
    for note in s["notes"]:
        print(f"  note: {cli_words(note)}")
