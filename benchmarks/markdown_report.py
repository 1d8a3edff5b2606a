"""Where the benchmark scripts put their results: one Markdown file, also printed."""

from __future__ import annotations

import os
from collections.abc import Sequence


def write_markdown(outdir: str, filename: str, lines: Sequence[str]) -> str:
    """Write ``lines`` to ``outdir/filename`` (the folder is created), print them, return the path."""
    os.makedirs(outdir, exist_ok=True)
    path = os.path.join(outdir, filename)
    text = "\n".join(lines) + "\n"
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(text, end="")
    return path
