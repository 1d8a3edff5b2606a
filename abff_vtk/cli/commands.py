"""The bodies of the ``abff-vtk`` subcommands (fit, eval, extract, demo, shape): options in, API calls, files out.

Each imports the parts of the toolkit it needs when it runs, so that
``abff-vtk --help`` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys

import numpy as np

from ..errors import ExtractionError, InputError, OutputFileError
from ..files import check_output_folder, check_outputs
from .outputs import (
    _check_fit_outputs,
    _fit_outputs,
    _nearest_folder,
    _output_names,
    _Outputs,
    _print_written,
)
from .status import EXIT_BRANCHES, EXIT_ERROR, _UsageError
from .summary import _print_summary, _report_extraction, _summary
from .words import cli_words


def fit_keywords(args: argparse.Namespace, *, picture=None, contours=()) -> dict:
    """The parsed fit options, one value each, as :func:`abff_vtk.fitting.options.fit_arguments` takes them.

    ``picture`` is the extraction's metadata when the contours were traced in a
    picture: then the size keywords are the picture's defaults
    (:func:`abff_vtk.fitting.pictures.picture_keywords`: ``size="auto"`` from
    17 up to :func:`abff_vtk.fitting.sizing.pixel_max_size` of ``contours``,
    an RMS tolerance of half ``--tolerance-px``); otherwise 17, 65 and the
    fit's own default.
    """
    from ..fitting.options import DEFAULT_MAX_SIZE

    keywords = dict(
        method=args.method, order=args.order, strategy=args.strategy, omega1=args.omega1,
        omega2=args.omega2, seed=args.seed, start=args.start,
    )  # fmt: skip
    if picture and contours:
        keywords.update(_picture_sizes(args, picture, contours))
        return keywords
    keywords.update(
        size=args.size if args.size is not None else ("auto" if picture else "17"),
        tolerance=args.tolerance,
        max_size=DEFAULT_MAX_SIZE if args.max_size is None else args.max_size,
        min_size=None,
    )  # fmt: skip
    return keywords


def _picture_sizes(args, picture, contours) -> dict:
    from ..fitting.pictures import picture_keywords

    return picture_keywords(
        contours, pixel_spacing=picture.get("pixel_spacing", (1.0, 1.0)), order=args.order,
        size=args.size, tolerance=args.tolerance, max_size=args.max_size,
        tolerance_px=_tolerance_px(args),
        anti_aliased=bool(picture.get("anti_aliased_mask", False)),
    )  # fmt: skip


def _tolerance_px(args) -> float:
    from ..fitting.pictures import DEFAULT_TOLERANCE_PX

    value = getattr(args, "tolerance_px", None)
    return DEFAULT_TOLERANCE_PX if value is None else value


def _is_points_file(path: str) -> bool:
    """Read as points? The shared rule (:func:`abff_vtk.io.input_kind`); names it does not
    know go on to the image reader, as before (OpenCV reads more than IMAGE_SUFFIXES)."""
    from ..io import input_kind

    try:
        return input_kind(path) == "points"
    except InputError:  # unknown suffix, or a damaged .npy: contours_from_file says why
        return False


def _load_contours(path: str, args) -> tuple[list[np.ndarray], dict]:
    """Contours and curve metadata from a points file or an image/volume."""
    contours, metadata, _ = _load_input(path, args)
    return contours, metadata


def _load_input(path: str, args):
    """Contours, curve metadata and the extraction result (None for a points file)."""
    from ..points import load_points

    if _is_points_file(path):
        y_down = getattr(args, "y_down", False)
        return [load_points(path)], ({"y_axis": "down (image rows)"} if y_down else {}), None
    from ..extraction import contours_from_file, extraction_options

    result = contours_from_file(path, max_pixels=args.max_pixels, **extraction_options(args))
    _report_extraction(path, result, quiet=getattr(args, "json", False))
    if len(result) == 0:
        raise ExtractionError(f"no contour was found in {path!r}: check the extraction options")
    return [c.points for c in result], result.metadata(), result


def _picture_title(path: str, label: str, report, picture) -> str:
    """The file, the contour, the grid, the error and the branches, on one line."""
    unit = " px" if picture is not None and picture.get("coordinates") == "pixel" else ""
    m, n = report.size
    parts = [os.path.basename(path), label, f"grid {m}x{n}"]
    if report.error is not None:
        parts.append(f"G={report.error.G:.3g} RMS={report.error.rms:.3g}{unit}")
    b = report.branches
    if b is not None:
        state = "certified" if b.certified else "sampled"
        parts.append(f"branches {b.count} ({b.additional} additional, {state})")
    return "  ".join(parts)


def _overview_title(path: str, drawn, contours: int) -> str:
    """The overview's title: the file, the curves drawn and their branches."""
    branches = [b for _, _, b in drawn if b is not None]
    extra = sum(b.additional for b in branches)
    count = sum(b.count for b in branches)
    uncertified = sum(not b.certified for b in branches)
    state = "certified" if not uncertified else f"{uncertified} uncertified"
    return (
        f"{os.path.basename(path)}  {len(drawn)} of {contours} contour(s) fitted  "
        f"branches {count} ({extra} additional, {state})"
    )


def _underneath(args, picture) -> dict:
    """``draw_fit``'s background options: the picture itself, for a 2-D image input."""
    if picture is None or picture.get("slice"):
        return {}
    from ..io import read_image

    return {
        "background": read_image(args.input, max_pixels=args.max_pixels),
        "pixel_spacing": tuple(picture["pixel_spacing"]),
        "origin": tuple(picture["origin"]),
    }


def _fit_group(args, index: int, group, extraction, metadata, picture):
    """The fit of one group of contours, and the outline(s) it was fitted to.

    A picture's single contour goes through
    :func:`abff_vtk.fitting.pictures.fit_picture_contour`, all its contours as
    one curve through :func:`~abff_vtk.fitting.pictures.fit_picture_curve`
    (simplified further when the fit would keep an additional branch); points
    are fitted as given.
    """
    from ..fitting import fit
    from ..fitting.options import fit_arguments

    if picture is not None and extraction is not None:
        from ..fitting.pictures import fit_picture_contour, fit_picture_curve

        keywords = fit_keywords(args)
        for name in ("size", "tolerance", "max_size", "min_size"):
            keywords.pop(name)
        sizes = dict(size=args.size, tolerance=args.tolerance, max_size=args.max_size)
        if len(group) == 1:
            fitted = fit_picture_contour(
                extraction, index, tolerance_px=_tolerance_px(args), **sizes, **keywords
            )
        else:  # --one-curve: the group is every contour of the extraction
            fitted = fit_picture_curve(
                extraction, tolerance_px=_tolerance_px(args), **sizes, **keywords
            )
        return fitted.result, list(fitted.points)
    arguments = fit_arguments(
        metadata=metadata, **fit_keywords(args, picture=picture, contours=group)
    )
    return fit(group if len(group) > 1 else group[0], **arguments), group


def _cmd_fit(args) -> int:
    from ..errors import AbffError
    from ..fitting.options import fit_arguments

    _check_fit_outputs(args, 1)
    try:  # a malformed option is a usage error (status 2), said before the input is read
        fit_arguments(**fit_keywords(args))
    except InputError as exc:
        raise _UsageError(str(exc)) from None
    contours, metadata, extraction = _load_input(args.input, args)
    groups = [contours] if (args.one_curve or len(contours) == 1) else [[c] for c in contours]
    # the number of curves is known now: check their numbered names, still before fitting
    per = _check_fit_outputs(args, len(groups)) if len(groups) > 1 else _fit_outputs(args, 1)
    picture = metadata if metadata.get("coordinates") in ("pixel", "world") else None
    # image rows run down: pictures (not volume slices, whose y is the volume's) are drawn so
    y_down = args.y_down or (
        picture is not None and (metadata["coordinates"] == "pixel" or not metadata["slice"])
    )
    # the picture drawn under every --png, read once
    underneath = _underneath(args, picture) if "png" in per[0] else {}
    strict_failed = False
    failed = []
    summaries = []
    drawn = []  # (curve, points, branches) of every curve, for the overview picture
    fit_arguments(metadata=metadata, **fit_keywords(args))  # every option checked before any fit
    with _Outputs() as outputs:
        for i, (group, files) in enumerate(zip(groups, per, strict=True)):
            label = "curve" if len(groups) == 1 else f"contour {i}"
            try:
                result, fitted = _fit_group(args, i, group, extraction, metadata, picture)
            except OutputFileError:
                raise
            except AbffError as exc:
                if len(groups) == 1:
                    raise
                # one contour that cannot be fitted: said, and the others are still fitted
                print(f"abff-vtk: error: {label} was not fitted: {cli_words(str(exc))}",
                      file=sys.stderr)  # fmt: skip
                failed.append(label)
                summaries.append({"contour": label, "points": len(np.concatenate(group)),
                                  "error": str(exc), "output": None, "outputs": []})  # fmt: skip
                continue
            points = np.concatenate(fitted)
            drawn.append((result.curve, points, result.report.branches))
            with outputs.file(files["curve"][1]) as temporary:
                result.curve.save(temporary)
            if "png" in files:
                from ..interop.picture import draw_fit

                with outputs.file(files["png"][1]) as temporary:
                    draw_fit(result.curve, points, filename=temporary,
                             branches=result.report.branches, y_down=y_down,
                             title=_picture_title(args.input, label, result.report, picture),
                             **underneath)  # fmt: skip
            if "vtk" in files or "vtp" in files:
                from ..interop.vtk_files import write_vti, write_vtp

                if "vtk" in files:
                    with outputs.file(files["vtk"][1]) as temporary:
                        write_vti(result.curve, temporary)
                if "vtp" in files:
                    with outputs.file(files["vtp"][1]) as temporary:
                        write_vtp(result.curve, temporary, branches=result.report.branches,
                                  points=points, expected=len(fitted))  # fmt: skip
            if "svg" in files:
                from ..interop.svg import write_svg

                with outputs.file(files["svg"][1]) as temporary:
                    write_svg(result.curve, temporary, branches=result.report.branches,
                              y_down=y_down,
                              title=_picture_title(args.input, label, result.report, picture))  # fmt: skip
            s = _summary(label, len(points), result.report)
            s["output"] = files["curve"][1]
            s["outputs"] = [name for _, name in files.values()]
            summaries.append(s)
            if not args.json:
                _print_summary(s)
            if result.report.branches is not None and not result.report.branches.ok:
                strict_failed = True
        if len(groups) > 1 and args.png is not None and drawn:
            from ..interop.picture import draw_fits

            with outputs.file(args.png) as temporary:
                draw_fits(drawn, filename=temporary, y_down=y_down,
                          title=_overview_title(args.input, drawn, len(groups)),
                          **underneath)  # fmt: skip
    # every file is in place now
    if args.json:
        print(json.dumps(summaries if len(summaries) > 1 else summaries[0], indent=1))
    else:
        _print_written(outputs.names)
    if failed:
        print(
            f"abff-vtk: error: {len(failed)} of {len(groups)} contour(s) were not fitted "
            f"({', '.join(failed)}); the others were written",
            file=sys.stderr,
        )
        return EXIT_ERROR
    return EXIT_BRANCHES if (args.strict and strict_failed) else 0


def _cmd_eval(args) -> int:
    from ..measures import _measure
    from ..spline import ImplicitBSpline
    from ..zeroset import zero_set

    curve = ImplicitBSpline.load(args.curve)
    contours, _ = _load_contours(args.input, args)
    if not contours:
        raise ExtractionError(f"no contour was found in {args.input!r}")
    points = np.concatenate(contours)
    zeros = zero_set(curve)
    # the branches and the distances from one nearest-chord search
    branches, err = _measure(curve, points, expected=len(contours), zeros=zeros)
    out = {"points": int(len(points)), "branches": branches.count, "expected": branches.expected,
           "additional": branches.additional, "certified": branches.certified}  # fmt: skip
    if err is not None:
        out.update(G=err.G, rms=err.rms, max=err.max)
    else:
        out.update(G=None, rms=None, max=None)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for key in ("G", "rms", "max"):
            print(f"{key}: {out[key]!r}" if out[key] is not None else f"{key}: n/a (no zero set)")
        cert = "certified" if out["certified"] else "sampled"
        print(f"branches: {out['branches']} (expected {out['expected']}, "
              f"additional {out['additional']}, {cert})")  # fmt: skip
    return EXIT_BRANCHES if (args.strict and out["branches"] != out["expected"]) else 0


def _cmd_extract(args) -> int:
    from ..extraction import contours_from_file, extraction_options
    from ..io import write_points_csv

    what = "points CSV (-o)"
    check_outputs([(what, args.output)], inputs=[args.input], make_folders=True)
    result = contours_from_file(args.input, max_pixels=args.max_pixels, **extraction_options(args))
    if len(result) == 0:
        raise ExtractionError(f"no contour was found in {args.input!r}")
    names = _output_names(args.output, len(result), ".csv")
    if len(names) > 1:  # still before writing anything
        check_outputs([(what, name) for name in names], inputs=[args.input], make_folders=True)
    with _Outputs() as outputs:
        for contour, name in zip(result, names, strict=True):
            with outputs.file(name) as temporary:
                write_points_csv(temporary, contour.points)
    for contour, name in zip(result, names, strict=True):
        kind = "hole" if contour.is_hole else "outline"
        print(f"wrote {name}: {len(contour.points)} points ({kind}, area {contour.area:.6g})")
    _report_extraction(args.input, result)
    return 0


def _cmd_demo(args) -> int:
    from ..fitting import fit
    from ..interop.picture import draw_fit
    from ..shapes import load_shape

    folder = args.output
    what = "demo output folder (-o)"
    if not folder:
        raise InputError(f"{what}: the name is empty")
    shape = load_shape(args.shape)
    curve_path = os.path.join(folder, f"{shape.name}.json")
    picture_path = os.path.join(folder, f"{shape.name}.png")
    exists = os.path.lexists(folder)
    if exists and not os.path.isdir(folder):
        raise OutputFileError(f"{what} {folder!r} exists and is not a folder; choose another -o")
    if exists:
        check_outputs([("demo curve JSON", curve_path), ("demo picture", picture_path)])
    else:  # made after the fit; check where it will be made
        check_output_folder(_nearest_folder(folder), what=what, path=folder)
    result = fit(shape.points, order=args.order)
    if not exists:
        try:
            os.makedirs(folder)
        except OSError as exc:
            raise OutputFileError(f"cannot make {what} {folder!r}: {exc.strerror or exc}") from None
    try:
        with _Outputs() as outputs:
            with outputs.file(curve_path) as temporary:
                result.curve.save(temporary)
            with outputs.file(picture_path) as temporary:
                draw_fit(result.curve, shape.points, filename=temporary,
                         branches=result.report.branches)  # fmt: skip
    except BaseException:
        if not exists:  # leave no empty folder behind
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        raise
    _print_summary(_summary(shape.name, len(shape.points), result.report))
    _print_written(outputs.names)
    return 0


def _cmd_shape(args) -> int:
    from ..io import write_points_csv
    from ..shapes import SHAPE_NAMES, load_shape

    if args.name is None:
        if args.output is not None:
            raise _UsageError("shape: -o needs a shape NAME (abff-vtk shape NAME -o FILE)")
        for name in SHAPE_NAMES:
            print(f"{name}: {load_shape(name).description}")
        return 0
    out = args.output or f"{args.name}.csv"
    check_outputs([("points CSV (-o)", out)], make_folders=True)
    points = load_shape(args.name).points
    with _Outputs() as outputs:
        with outputs.file(out) as temporary:
            write_points_csv(temporary, points)
    _print_written(outputs.names)
    return 0
