"""The files a command writes: their names, their checks before any work, their atomic commit, the "wrote" lines.

Every command checks all the files it will write before any work
(:func:`abff_vtk.files.check_outputs`); the files are then written beside their
destinations under temporary names (:class:`_Outputs`) and renamed into place
together once all of them are complete.  See :mod:`abff_vtk.cli`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence

from ..errors import AbffError, InputError, OutputFileError
from ..files import atomic_path, check_outputs


class _Outputs:
    """The files one command writes, staged and then renamed into place together.

    ``with _Outputs() as outputs:`` then, for each file, ``with outputs.file(name)
    as temporary:`` and write ``temporary``.  When the outer block ends without an
    exception every temporary is renamed to its destination; on an exception all
    of them are removed and no destination changes.
    """

    def __init__(self) -> None:
        self._stack = contextlib.ExitStack()
        self.names: list[str] = []

    def __enter__(self) -> _Outputs:
        self._stack.__enter__()
        return self

    def __exit__(self, *exc_info) -> bool:
        return bool(self._stack.__exit__(*exc_info))

    @contextlib.contextmanager
    def file(self, name: str) -> Iterator[str]:
        folder = os.path.dirname(os.path.abspath(name))
        if not os.path.isdir(folder):  # checked before any work: made now, at the first write
            try:
                os.makedirs(folder, exist_ok=True)
            except OSError as exc:
                raise OutputFileError(
                    f"cannot make the folder {folder!r} for {name!r}: {exc.strerror or exc}"
                ) from None
        temporary = self._stack.enter_context(atomic_path(name))
        try:
            yield temporary
        except AbffError as exc:  # name the destination, not the temporary
            text = str(exc)
            if temporary not in text:
                raise
            raise type(exc)(text.replace(temporary, name)) from exc
        self.names.append(name)


def _output_names(out: str, count: int, default_suffix: str = ".json") -> list[str]:
    """``out`` for one contour, else ``STEM_0.EXT``, ``STEM_1.EXT``... (one per contour)."""
    if count == 1:
        return [out]
    stem, ext = os.path.splitext(out)
    return [f"{stem}_{i}{ext or default_suffix}" for i in range(count)]


#: The files ``fit`` writes per curve: (key, what for messages, option attribute).
_FIT_OUTPUTS = (
    ("curve", "curve JSON (-o)", "output"),
    ("png", "picture (--png)", "png"),
    ("vtk", "field (--vtk)", "vtk"),
    ("vtp", "curve polylines (--vtp)", "vtp"),
    ("svg", "curve drawing (--svg)", "svg"),
)


def _fit_outputs(args, count: int) -> list[dict[str, tuple[str, str]]]:
    """Per curve, ``{key: (what, file name)}`` of every file ``fit`` writes."""
    per: list[dict[str, tuple[str, str]]] = [{} for _ in range(count)]
    for key, what, attribute in _FIT_OUTPUTS:
        base = getattr(args, attribute)
        if base is None:
            continue
        for files, name in zip(per, _output_names(base, count), strict=True):
            files[key] = (what, name)
    return per


def _check_fit_outputs(args, count: int) -> list[dict[str, tuple[str, str]]]:
    """Check every destination of ``fit`` for ``count`` curves, before any work."""
    if count == 1:  # the names themselves: their suffixes
        if args.png is not None:
            from ..interop.picture import check_picture_name

            check_picture_name(args.png)
        for option, suffix in (("vtk", ".vti"), ("vtp", ".vtp"), ("svg", ".svg")):
            name = getattr(args, option)
            if name is not None and not name.lower().endswith(suffix):
                raise InputError(f"--{option} {name!r}: the file name must end in {suffix}")
    per = _fit_outputs(args, count)
    items = [item for files in per for item in files.values()]
    if count > 1 and args.png is not None:  # the overview of every curve, under the name given
        from ..interop.picture import check_picture_name

        items.append(("overview picture (--png)", check_picture_name(args.png)))
    check_outputs(items, inputs=[args.input], make_folders=True)
    return per


def _nearest_folder(path: str) -> str:
    """The nearest existing ancestor of ``path`` (the folder ``makedirs`` would write in)."""
    folder = os.path.dirname(os.path.abspath(path))
    while not os.path.lexists(folder) and os.path.dirname(folder) != folder:
        folder = os.path.dirname(folder)
    return folder


def _print_written(names: Sequence[str]) -> None:
    for name in names:
        print(f"wrote {name}")
