"""VTK pipeline algorithms: fit a curve inside a VTK pipeline, or read a fitted curve.

Both algorithms are ``VTKPythonAlgorithmBase`` subclasses with two outputs:

* port 0, ``vtkImageData``: the field ``f`` sampled on the curve's domain
  (point data ``"f"`` and ``"grad"``, see :func:`abff_vtk.interop.to_image_data`);
* port 1, ``vtkPolyData``: the curve's branches as labelled polylines
  (cell data ``"branch_id"``, ``"additional"``, ``"closed"``, see
  :func:`abff_vtk.interop.zero_set_lines`), from the certified zero set.

Both outputs carry the curve's JSON in the field data ``"abff_curve"`` (the
curve is serialised once for both).

Port 1 of :class:`FitFilter` is the fit's own branch report
(``GetResult().report.branches``, one main branch per input contour), so the
filter labels every branch exactly as :func:`abff_vtk.fit`'s report, the
command line's picture and its ``.vtp`` file do.  :class:`CurveSource` has no
fit: it labels the branches with :func:`abff_vtk.measures.branch_report` and
:meth:`~CurveSource.SetExpectedBranches` main branches (the longest).
:meth:`~_CurveOutputs.SetResolution` sets the samples ``(rows, columns)`` =
``(ny, nx)`` of the field image on port 0 only (rows along ``y`` first, like a
grid's ``size``; the image has VTK's dimensions ``(nx, ny, 1)``); the
polylines of port 1 do not depend on it and are not made again when only the
resolution changes.

:class:`FitFilter` takes ``vtkPolyData`` (its polylines, or else its points in
order, are the contours) or ``vtkImageData`` (contours are extracted at an
iso-level by :func:`abff_vtk.extraction.extract_contours`) and runs
:func:`abff_vtk.fit`.  :class:`CurveSource` reads a curve JSON file (or takes a
curve object).  Parameters are set with ``SetXxx`` methods that call
``Modified()`` only when the value changes, so the pipeline re-executes exactly
when something changed; a change of the field's resolution re-samples without
fitting again.

Failures inside a pipeline never raise into the host: ``RequestData`` reports
the reason through VTK's error mechanism (an ``ErrorEvent`` on the algorithm,
or VTK's output window when nobody observes it), keeps it in
:attr:`~FitFilter.last_error`, and returns 0.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase
from vtkmodules.vtkCommonCore import vtkOutputWindow
from vtkmodules.vtkCommonDataModel import vtkDataObject, vtkImageData, vtkPolyData
from vtkmodules.vtkCommonExecutionModel import vtkAlgorithm, vtkStreamingDemandDrivenPipeline

from ..errors import AbffError, InputError
from ..fitting.options import DEFAULT_MAX_SIZE, AutoSize, _check_seed, fit_arguments, parse_size
from ..fitting.pictures import DEFAULT_TOLERANCE_PX, check_tolerance_px
from ..measures import branch_report
from ..spline import ImplicitBSpline
from .vtk_contours import contours_from_polydata
from .vtk_data import (
    DEFAULT_RESOLUTION,
    _as_point_array,
    _attach_curve,
    _check_int,
    _curve_json,
    _FunctionHolder,
    _resolution,
    _sampled_image,
    as_curve,
)
from .vtk_lines import _branch_polylines, _check_branches

__all__ = ["FitFilter", "CurveSource", "contours_from_polydata"]

_SDDP = vtkStreamingDemandDrivenPipeline

#: Component names of :meth:`FitFilter.SetChannel` (colour, and luminance + alpha).
_CHANNELS = ("gray", "grey", "red", "green", "blue", "alpha", "r", "g", "b", "a", "luminance", "l")


def _fit_function():
    import abff_vtk

    fit = getattr(abff_vtk, "fit", None)
    if fit is None:
        raise AbffError("abff_vtk.fit is not available in this installation")
    return fit


class _CurveOutputs(VTKPythonAlgorithmBase):
    """Shared machinery: two outputs (field image, curve polylines) and error reporting."""

    def __init__(self, n_inputs: int) -> None:
        VTKPythonAlgorithmBase.__init__(
            self, nInputPorts=n_inputs, inputType="vtkDataObject", nOutputPorts=2
        )
        self._resolution = _resolution(DEFAULT_RESOLUTION)
        self._expected = 1
        self._curve: ImplicitBSpline | None = None
        self._function = _FunctionHolder()  # GetImplicitFunction(): one object, always
        # the last curve's JSON text and labelled polylines, and what they were made from
        self._made: tuple | None = None
        #: Message of the last failure, ``None`` after a successful run.
        self.last_error: str | None = None
        #: Number of times ``RequestData`` ran (for checking pipeline behaviour).
        self.execution_count = 0

    # -- ports ---------------------------------------------------------------
    def FillOutputPortInformation(self, port, info):  # noqa: N802 - VTK API
        info.Set(vtkDataObject.DATA_TYPE_NAME(), "vtkImageData" if port == 0 else "vtkPolyData")
        return 1

    def RequestInformation(self, request, inInfo, outInfo):  # noqa: N802
        ny, nx = self._resolution
        outInfo.GetInformationObject(0).Set(_SDDP.WHOLE_EXTENT(), (0, nx - 1, 0, ny - 1, 0, 0), 6)
        return 1

    # -- parameters ------------------------------------------------------------
    def SetResolution(self, rows, columns=None) -> None:  # noqa: N802
        """Samples ``(rows, columns)`` = ``(ny, nx)`` of the field image on output port 0.

        Rows along ``y`` first, like a grid's ``size``; one value: the same on
        both axes.  The image has VTK's dimensions ``(nx, ny, 1)``.  The
        polylines of port 1 are the certified zero set and do not depend on it.
        """
        value = _resolution(rows if columns is None else (rows, columns))
        if value != self._resolution:
            self._resolution = value
            self.Modified()

    def GetResolution(self) -> tuple[int, int]:  # noqa: N802
        """``(rows, columns)`` = ``(ny, nx)``, as :meth:`SetResolution` takes them."""
        return self._resolution

    def SetExpectedBranches(self, expected: int) -> None:  # noqa: N802
        """Number of main branches (the longest); further ones are flagged ``additional``.

        Used by :class:`CurveSource`.  :class:`FitFilter` labels the branches
        with the fit's own report (one main branch per input contour) and uses
        this value only when the fit has no branch report.
        """
        expected = _check_int(expected, "expected branches", 0)
        if expected != self._expected:
            self._expected = expected
            self.Modified()

    def GetExpectedBranches(self) -> int:  # noqa: N802
        return self._expected

    # -- results ---------------------------------------------------------------
    def GetCurve(self) -> ImplicitBSpline | None:  # noqa: N802
        """The curve of the last successful execution (``None`` before)."""
        return self._curve

    def GetImplicitFunction(self):  # noqa: N802
        """The curve as a ``vtkImplicitFunction``: the same object on every call, following each new curve.

        Give it to a ``vtkCutter``, ``vtkClipPolyData``, ``vtkExtractGeometry``
        ... once, even before the first ``Update()``: after every execution
        that makes a new curve (an input or a parameter changed) it is that
        curve's field, exactly :func:`~abff_vtk.interop.to_implicit_function`'s
        values and gradients, and its ``GetMTime()`` has moved, so those
        filters execute again on their next ``Update()``.  It is not an input
        of theirs, so update this algorithm first (or build the pipeline so
        that it is upstream).  Before the first curve it is
        :data:`~abff_vtk.interop.vtk_data.NOT_FITTED_VALUE` (1.0, outside)
        everywhere; after a failed execution it keeps the last curve, like
        :meth:`GetCurve`.

        Returns
        -------
        vtkmodules.vtkCommonDataModel.vtkImplicitSum
            A sum of one term with weight 1 (the term is swapped, the sum stays).
        """
        return self._function.function

    # -- helpers ---------------------------------------------------------------
    def _report_error(self, message: str) -> None:
        """Report like ``vtkErrorMacro``: ErrorEvent if observed, else the output window."""
        self.last_error = message
        if self.HasObserver("ErrorEvent"):
            self.InvokeEvent("ErrorEvent", message)
        else:
            vtkOutputWindow.GetInstance().DisplayErrorText(
                f"ERROR: In {type(self).__name__}: {message}\n"
            )

    def _write_outputs(self, curve: ImplicitBSpline, outInfo, branches=None) -> None:
        """Port 0: the field sampled at the resolution; port 1: the labelled branches.

        ``branches`` is the curve's report when known (a fit's), else it is
        made from :meth:`SetExpectedBranches` (and the points of a fit without
        a report).  The curve's JSON and the polylines are made once per curve
        and labelling, not again when only the resolution changed.
        """
        points = self._label_points()
        made = (curve, branches, points)  # the same objects (kept alive here) and expected count
        known = self._made is not None and self._made[1] == self._expected
        if not known or any(a is not b for a, b in zip(self._made[0], made, strict=True)):
            if branches is None:
                data = None if points is None else _as_point_array(points)
                branches = branch_report(curve, expected=self._expected, points=data)
            text = _curve_json(curve)
            lines = _branch_polylines(curve, _check_branches(branches), text)
            self._made = (made, self._expected, text, lines)
        _, _, text, lines = self._made
        ny, nx = self._resolution
        image = _sampled_image(curve, nx, ny, gradient=True)
        _attach_curve(image, curve, text)
        vtkImageData.GetData(outInfo, 0).ShallowCopy(image)
        vtkPolyData.GetData(outInfo, 1).ShallowCopy(lines)
        self._curve = curve
        self._function.follow(curve)

    def _label_points(self):
        """Points that decide the main branches when there is no report (``None``: the longest)."""
        return None

    def RequestData(self, request, inInfo, outInfo):  # noqa: N802
        self.execution_count += 1
        try:
            self._execute(inInfo, outInfo)
        except AbffError as exc:
            self._report_error(str(exc))
            return 0
        except Exception as exc:  # a bug must not kill the host application
            self._report_error(f"unexpected {type(exc).__name__}: {exc}")
            return 0
        self.last_error = None
        return 1

    def _execute(self, inInfo, outInfo) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class FitFilter(_CurveOutputs):
    """Fit an algebraic B-spline curve to the contours of the input, in a VTK pipeline.

    Input port 0: ``vtkPolyData`` (contours as closed polylines, 2-point line
    soup as ``vtkContourFilter`` or ``vtkCutter`` give it, or ordered points:
    see :func:`~abff_vtk.interop.contours_from_polydata`) or ``vtkImageData``
    (contours extracted at :meth:`SetLevel`).  Output port
    0: the fitted field as ``vtkImageData``; output port 1: the fitted curve as
    ``vtkPolyData`` (see the module docstring).

    Parameters are those of :func:`abff_vtk.fit` and of ``abff-vtk fit``
    (``SetMethod``, ``SetOrder``, ``SetSize``, with ``SetMaxSize`` and
    ``SetTolerance`` for ``SetSize("auto")``; ``SetStrategy`` and ``SetSeed``
    for the :class:`~abff_vtk.fitting.options.ABFFOptions` of method
    ``"abff"``, ``SetOmega1`` and ``SetOmega2`` for method ``"af"``),
    checked by the same validator as :func:`abff_vtk.fit`
    (:func:`abff_vtk.fitting.options.check_fit_options`)
    together with the filter's other fit options, so a combination that
    :func:`abff_vtk.fit` would refuse (for instance a size under ``2K - 1``
    for the order ``K``) is refused by the setter and never stored; plus the
    sampling of the field image (``SetResolution``).

    For image input, the extraction options of ``abff-vtk fit IMAGE`` (see
    :func:`abff_vtk.extraction.extract_contours`): the iso-level
    (``SetLevel``), the side of it that is the objects (``SetInvert``), which
    contours are fitted (``SetContours``: the largest object with its holes,
    or all objects with their holes; all of them with one curve), the
    smallest area kept (``SetMinArea``), whether holes are kept
    (``SetHoles``), the width of the thin parts and gaps removed before
    tracing (``SetMinWidth``, in pixels; by default twice the fidelity
    tolerance ``SetTolerancePx``), the component of colour scalars
    (``SetChannel``), the label of a label image (``SetLabel``), the
    smoothing of a binary mask's staircase (``SetMaskSmoothing``) and the
    resampling of the contours (``SetNumPoints`` or ``SetPointSpacing``).
    Each setter says its command-line option; ``None`` is the default of
    those that have no value of their own.

    Sizes. An image's contours are fitted as the command line fits a
    picture's (:mod:`abff_vtk.fitting.pictures`): without ``SetSize`` the
    grid is searched (``size="auto"``) from 17 up to
    :func:`~abff_vtk.fitting.sizing.pixel_max_size` of the contours, until
    the RMS distance is half of ``SetTolerancePx`` pixels; a single contour
    whose fit keeps an additional branch is simplified further, in its own
    region, until none is (:func:`~abff_vtk.fitting.pictures.fit_picture_contour`;
    the report's notes say how far, and port 1 then has one main branch per
    outline left).  Several contours (holes, or ``SetContours("all")``) are
    fitted together as traced, with the picture's size search.  An explicit
    ``SetSize`` wins over the search, for images too (a single contour is
    still simplified further when its fit needs it); ``SetSize(None)`` goes
    back to the defaults; ``SetSize("auto")`` is the search with
    ``SetMaxSize`` and ``SetTolerance`` (for images, the picture's search
    with those limits).  ``vtkPolyData`` input is fitted on ``GetSize()``,
    17 x 17 unless set, or searched with ``SetSize("auto")``;
    ``SetTolerancePx`` and the extraction options do not apply to it.

    Port 1 holds the branches of the fit's report (``GetResult().report.branches``):
    ``"branch_id"`` is its ``branch_ids``, ``"additional"`` its
    ``is_additional`` and ``"closed"`` its ``closed``.

    Examples
    --------
    >>> from abff_vtk.interop import FitFilter
    >>> fit_filter = FitFilter()
    >>> fit_filter.SetMethod("dff")
    >>> fit_filter.SetOrder(3)
    >>> fit_filter.GetMethod(), fit_filter.GetOrder(), fit_filter.GetSize()
    ('dff', 3, (17, 17))
    >>> fit_filter.SetSize("auto")     # search the grid, up to 33 x 33
    >>> fit_filter.SetMaxSize(33)
    >>> fit_filter.GetSize(), fit_filter.GetMaxSize(), fit_filter.GetTolerance()
    ('auto', 33, None)
    >>> fit_filter.GetNumberOfInputPorts(), fit_filter.GetNumberOfOutputPorts()
    (1, 2)
    """

    def __init__(self) -> None:
        super().__init__(n_inputs=1)
        self._method = "abff"
        self._order = 3
        self._size: Any = (17, 17)  # (m, n), "auto" or an AutoSize
        self._strategy: Any = None
        self._seed = 0
        self._omega1 = 1e-4
        self._omega2 = 1e-6
        self._tolerance: float | None = None
        self._max_size: int | None = None
        self._size_set = False  # SetSize called: its grid for image input too
        self._level: float | None = None
        self._contour_mode = "largest"
        self._invert: bool | None = None
        self._min_area: float | None = None
        self._holes = True
        self._min_width: float | None = None
        self._channel: int | str | None = None
        self._label: int | None = None
        self._mask_smoothing = 20
        self._num_points: int | None = None
        self._point_spacing: float | None = None
        self._tolerance_px = DEFAULT_TOLERANCE_PX
        self._cache_key: tuple | None = None
        self._result: Any = None
        self._points: list[np.ndarray] | None = None
        #: Number of fits actually computed (re-sampling alone does not fit again).
        self.fit_count = 0

    def FillInputPortInformation(self, port, info):  # noqa: N802
        info.Remove(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE())
        info.Append(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkPolyData")
        info.Append(vtkAlgorithm.INPUT_REQUIRED_DATA_TYPE(), "vtkImageData")
        return 1

    def SetInputData(self, data) -> None:  # noqa: N802
        """Connect a data object directly (like ``vtkPolyDataAlgorithm.SetInputData``)."""
        self.SetInputDataObject(0, data)

    def RequestUpdateExtent(self, request, inInfo, outInfo):  # noqa: N802
        # an image input is needed whole, whatever part of the field is asked for
        info = inInfo[0].GetInformationObject(0)
        if info is not None and info.Has(_SDDP.WHOLE_EXTENT()):
            info.Set(_SDDP.UPDATE_EXTENT(), info.Get(_SDDP.WHOLE_EXTENT()), 6)
        return 1

    # -- parameters ------------------------------------------------------------
    def _set(self, name: str, value) -> None:
        if getattr(self, name) != value:
            setattr(self, name, value)
            self.Modified()

    def _fit_options(self) -> dict[str, Any]:
        """The fit options the filter holds, one value each (see :func:`~abff_vtk.fitting.options.fit_arguments`)."""
        return dict(
            method=self._method,
            order=self._order,
            size=self._size,
            strategy=self._strategy,
            seed=self._seed,
            omega1=self._omega1,
            omega2=self._omega2,
            tolerance=self._tolerance,
            max_size=DEFAULT_MAX_SIZE if self._max_size is None else self._max_size,
        )

    def _fit_arguments(self) -> dict[str, Any]:
        """The keyword arguments of :func:`abff_vtk.fit` for the filter's options."""
        return fit_arguments(**self._fit_options())

    def _check_change(self, name: str, value) -> dict[str, Any]:
        """Validate the filter's fit options with ``name`` set to ``value``; return :func:`fit`'s arguments.

        The one validator of :func:`abff_vtk.fit`
        (:func:`~abff_vtk.fitting.options.check_fit_options`, through
        :func:`~abff_vtk.fitting.options.fit_arguments`) checks the whole
        combination (a size must fit the order and the method).  When
        ``value`` is valid on its own but not with the filter's other options,
        the error says which stored option it conflicts with.

        Raises
        ------
        InputError
        """
        options = self._fit_options()
        options[name] = DEFAULT_MAX_SIZE if (name, value) == ("max_size", None) else value
        try:
            return fit_arguments(**options)
        except InputError as exc:
            if name in ("method", "order"):
                fit_arguments(size=7, **{name: value})  # a bad value alone: its own message
                if "max_size" in str(exc):
                    raise InputError(
                        f"{name} {value!r} does not fit the filter's current max size "
                        f"{self._max_size}: {exc}; set a max size that fits first"
                    ) from None
                if "size" in str(exc):
                    size = self._size
                    shown = f"{size[0]}x{size[1]}" if isinstance(size, tuple) else repr(size)
                    raise InputError(
                        f"{name} {value!r} does not fit the filter's current size {shown}: "
                        f"{exc}; set a size that fits first"
                    ) from None
            raise

    def SetMethod(self, method: str) -> None:  # noqa: N802
        """One of :data:`abff_vtk.fitting.METHODS`: ``"abff"`` (default), ``"af"`` or ``"dff"``."""
        self._set("_method", self._check_change("method", method)["method"])

    def GetMethod(self) -> str:  # noqa: N802
        return self._method

    def SetOrder(self, order: int) -> None:  # noqa: N802
        """B-spline order ``K``, 3 (quadratic) or 4 (cubic); the size must be at least ``2K - 1``."""
        self._set("_order", self._check_change("order", order)["order"])

    def GetOrder(self) -> int:  # noqa: N802
        return self._order

    def SetSize(self, rows, columns=None) -> None:  # noqa: N802
        """Coefficient grid size, as passed to ``fit(size=...)``: ``N``, ``(m, n)``, ``"MxN"``, ``"auto"``.

        Each side must be at least ``2K - 1`` for the order ``K`` (5 for order
        3, 7 for order 4), within the limits :func:`abff_vtk.fit` sets for the
        method.  A size set here is used for every input, images included
        (instead of their size search).

        ``"auto"`` searches the size (:class:`~abff_vtk.fitting.options.AutoSize`)
        up to :meth:`SetMaxSize`, until the RMS distance is :meth:`SetTolerance`:
        for image input that is the picture's search (by default up to
        :func:`~abff_vtk.fitting.sizing.pixel_max_size` and half of
        :meth:`SetTolerancePx` pixels, as without ``SetSize``), for
        ``vtkPolyData`` the fit's (by default up to 65 and 1e-3 of the
        points' extent).  An :class:`~abff_vtk.fitting.options.AutoSize`
        object is used as it is, for both.

        ``SetSize(None)`` goes back to the defaults: the picture's size search
        for image input, 17 x 17 for ``vtkPolyData``.
        """
        if rows is None and columns is None:
            if self._size_set or self._size != (17, 17):
                self._check_change("size", (17, 17))
                self._size, self._size_set = (17, 17), False
                self.Modified()
            return
        if isinstance(rows, str) and columns is None and rows.strip().lower() == "auto":
            size: Any = "auto"
            self._check_change("size", size)
        else:
            size = parse_size(rows if columns is None else (rows, columns))
            if not isinstance(size, AutoSize):
                size = self._check_change("size", size)["size"]
            else:
                self._check_change("size", size)
        if size != self._size or not self._size_set:
            self._size, self._size_set = size, True
            self.Modified()

    def GetSize(self):  # noqa: N802
        """The grid: ``(m, n)`` (17 x 17 unless set), ``"auto"`` or the ``AutoSize`` given.

        Without ``SetSize`` image input searches the size; the grid a fit
        chose is ``GetResult().report.size``.
        """
        return self._size

    def SetMaxSize(self, max_size: int | None) -> None:  # noqa: N802
        """With size ``"auto"``: the largest ``m`` or ``n`` tried (``--max-size``).

        An integer from ``2K - 1`` (for the order ``K``) to 1025; ``None``
        (default): for image input :func:`~abff_vtk.fitting.sizing.pixel_max_size`
        of the contours (one knot interval per 3 pixels of their extent, at
        least 17), for ``vtkPolyData`` 65.  No effect on a fixed size.
        """
        if max_size is not None:
            self._check_change("max_size", max_size)
            max_size = int(max_size)
        self._set("_max_size", max_size)

    def GetMaxSize(self) -> int | None:  # noqa: N802
        return self._max_size

    def SetTolerance(self, tolerance: float | None) -> None:  # noqa: N802
        """With size ``"auto"``: the target RMS distance, in input (world) units (``--tolerance``).

        A finite number greater than 0; ``None`` (default): half of
        :meth:`SetTolerancePx` pixels for image input (and a largest distance
        of one tolerance), 1e-3 of the points' extent for ``vtkPolyData``.
        No effect on a fixed size.
        """
        if tolerance is not None:
            self._check_change("tolerance", tolerance)
            tolerance = float(tolerance)
        self._set("_tolerance", tolerance)

    def GetTolerance(self) -> float | None:  # noqa: N802
        return self._tolerance

    def SetOmega1(self, omega1: float) -> None:  # noqa: N802
        """Method ``"af"``: the weight of the normal term (default 1e-4; ``--omega1``)."""
        self._check_change("omega1", omega1)
        self._set("_omega1", float(omega1))

    def GetOmega1(self) -> float:  # noqa: N802
        return self._omega1

    def SetOmega2(self, omega2: float) -> None:  # noqa: N802
        """Method ``"af"``: the weight of the thin-plate term (default 1e-6; ``--omega2``)."""
        self._check_change("omega2", omega2)
        self._set("_omega2", float(omega2))

    def GetOmega2(self) -> float:  # noqa: N802
        return self._omega2

    def SetStrategy(self, strategy) -> None:  # noqa: N802
        """ABFF's calibration strategy (object or name), ``ABFFOptions(strategy=...)``; ``None``: default.

        Validated like :func:`abff_vtk.fit` does; the value is kept as given
        (a name stays a name).
        """
        if isinstance(strategy, str) and strategy == "":
            strategy = None
        self._check_change("strategy", strategy)
        self._set("_strategy", strategy)

    def GetStrategy(self):  # noqa: N802
        return self._strategy

    def SetSeed(self, seed: int) -> None:  # noqa: N802
        """Seed of the random selection methods, a non-negative integer (``--seed``)."""
        self._check_change("seed", seed)
        self._set("_seed", _check_seed(seed))

    def GetSeed(self) -> int:  # noqa: N802
        return self._seed

    def SetLevel(self, level: float | None) -> None:  # noqa: N802
        """Iso-level for image input (``None``: the extractor's default)."""
        if level is not None:
            level = float(level)
            if not np.isfinite(level):
                raise InputError(f"level must be finite, got {level!r}")
        self._set("_level", level)

    def GetLevel(self) -> float | None:  # noqa: N802
        return self._level

    def SetContours(self, mode: str) -> None:  # noqa: N802
        """For image input: ``"largest"`` object (default) or ``"all"`` objects."""
        if mode not in ("largest", "all"):
            raise InputError(f'contours must be "largest" or "all", got {mode!r}')
        self._set("_contour_mode", mode)

    def GetContours(self) -> str:  # noqa: N802
        return self._contour_mode

    def SetInvert(self, invert: bool | None) -> None:  # noqa: N802
        """For image input: which side of the level is the objects.

        ``True``: below it (dark objects on a light background); ``False``:
        above it; ``None`` (default): the side that leaves most of the image
        border as background (``--invert`` / ``--no-invert`` of the command line).
        """
        if invert is not None and not isinstance(invert, (bool, np.bool_)):
            raise InputError(
                f"invert must be True (objects below the level), False (above it) or None "
                f"(the side the image border says), got {invert!r}"
            )
        self._set("_invert", None if invert is None else bool(invert))

    def GetInvert(self) -> bool | None:  # noqa: N802
        return self._invert

    def SetMinArea(self, min_area: float | None) -> None:  # noqa: N802
        """For image input: drop contours enclosing less area (world units squared; ``--min-area``).

        ``None`` (default): the extractor's default, the larger of a few
        pixels and a small fraction of the largest contour's area; ``0``
        keeps every contour.
        """
        if min_area is not None:
            if isinstance(min_area, bool) or not isinstance(
                min_area, (int, float, np.integer, np.floating)
            ):
                raise InputError(
                    f"min_area must be a number >= 0 (an area) or None (the default), got "
                    f"{min_area!r}"
                )
            min_area = float(min_area)
            if not (np.isfinite(min_area) and min_area >= 0):
                raise InputError(
                    f"min_area must be a finite number >= 0 (0 keeps every contour), got "
                    f"{min_area!r}"
                )
        self._set("_min_area", min_area)

    def GetMinArea(self) -> float | None:  # noqa: N802
        return self._min_area

    def SetHoles(self, holes: bool) -> None:  # noqa: N802
        """For image input: keep the boundaries of holes (default ``True``; ``--no-holes``)."""
        if not isinstance(holes, (bool, np.bool_)):
            raise InputError(f"holes must be True or False, got {holes!r}")
        self._set("_holes", bool(holes))

    def GetHoles(self) -> bool:  # noqa: N802
        return self._holes

    def SetChannel(self, channel: int | str | None) -> None:  # noqa: N802
        """For multi-component image scalars (colour): the component the contours are traced in.

        ``"gray"`` (the luma of red, green and blue; alpha ignored), ``"red"``,
        ``"green"``, ``"blue"``, ``"alpha"`` (or ``r``, ``g``, ``b``, ``a``;
        ``"luminance"`` and ``"alpha"`` for two components), or an index
        into the scalars' components in VTK's order (red, green, blue, alpha);
        ``None`` (default): gray (``--channel``, whose indices count in
        OpenCV's blue, green, red order instead).  Single-component scalars
        take only ``None``, ``"gray"`` or 0.
        """
        if channel is not None:
            if isinstance(channel, str):
                key = channel.strip().lower()
                if key not in _CHANNELS and not key.isdigit():
                    raise InputError(
                        f"channel must be one of {', '.join(_CHANNELS)}, a component index "
                        f"(0 = red in VTK's order) or None (gray), got {channel!r}"
                    )
                channel = int(key) if key.isdigit() else key
            elif isinstance(channel, (bool, np.bool_)) or not isinstance(
                channel, (int, np.integer)
            ):
                raise InputError(
                    f"channel must be a name ({', '.join(_CHANNELS)}), a component index or "
                    f"None (gray), got {channel!r}"
                )
            else:
                channel = _check_int(channel, "channel (a component index)", 0)
        self._set("_channel", channel)

    def GetChannel(self) -> int | str | None:  # noqa: N802
        return self._channel

    def SetLabel(self, label: int | None) -> None:  # noqa: N802
        """For label images: trace the boundary of the pixels equal to ``label`` (``--label``).

        ``None`` (default): threshold at :meth:`SetLevel` instead.
        """
        if label is not None:
            if isinstance(label, (bool, np.bool_)) or not isinstance(label, (int, np.integer)):
                raise InputError(f"label must be an integer or None, got {label!r}")
            label = int(label)
        self._set("_label", label)

    def GetLabel(self) -> int | None:  # noqa: N802
        return self._label

    def SetMaskSmoothing(self, passes: int) -> None:  # noqa: N802
        """For image input: Taubin smoothing passes on a binary mask's staircase (default 20).

        From 0 (none) to :data:`~abff_vtk.extraction.outline.MAX_MASK_SMOOTHING`
        (``--mask-smoothing``).
        """
        from ..extraction.outline import MAX_MASK_SMOOTHING

        passes = _check_int(passes, "mask smoothing (passes)", 0)
        if passes > MAX_MASK_SMOOTHING:
            raise InputError(
                f"mask smoothing must be from 0 to {MAX_MASK_SMOOTHING} passes, got {passes}"
            )
        self._set("_mask_smoothing", passes)

    def GetMaskSmoothing(self) -> int:  # noqa: N802
        return self._mask_smoothing

    def SetNumPoints(self, num_points: int | None) -> None:  # noqa: N802
        """For image input: resample each contour to this many points, uniform in arc length.

        From 3 to :data:`~abff_vtk.extraction.outline.MAX_NUM_POINTS`
        (``--num-points``); ``None`` (default): the traced points.  Not
        together with :meth:`SetPointSpacing`.
        """
        if num_points is not None:
            from ..extraction.outline import _check_num_points

            num_points = _check_num_points(num_points)
            if self._point_spacing is not None:
                raise InputError(
                    "give either a number of points or a point spacing, not both: "
                    "SetPointSpacing(None) first"
                )
        self._set("_num_points", num_points)

    def GetNumPoints(self) -> int | None:  # noqa: N802
        return self._num_points

    def SetPointSpacing(self, spacing: float | None) -> None:  # noqa: N802
        """For image input: resample each contour to points this far apart (world units).

        A positive finite number (``--spacing``); ``None`` (default): the
        traced points.  Not together with :meth:`SetNumPoints`.
        """
        if spacing is not None:
            from ..extraction.outline import _check_spacing

            spacing = _check_spacing(spacing)
            if self._num_points is not None:
                raise InputError(
                    "give either a number of points or a point spacing, not both: "
                    "SetNumPoints(None) first"
                )
        self._set("_point_spacing", spacing)

    def GetPointSpacing(self) -> float | None:  # noqa: N802
        return self._point_spacing

    def SetMinWidth(self, min_width: float | None) -> None:  # noqa: N802
        """For image input: remove parts and gaps at most this many pixels wide before tracing.

        One-pixel necks, spurs and cracks (see
        :mod:`abff_vtk.extraction.simplify`); from 0 (trace the image as it
        is) to 64 pixels.  ``None`` (default): twice :meth:`SetTolerancePx`,
        as ``abff-vtk fit --min-width`` does.
        """
        if min_width is not None:
            from ..extraction.simplify import check_min_width

            min_width = check_min_width(min_width)
        self._set("_min_width", min_width)

    def GetMinWidth(self) -> float | None:  # noqa: N802
        """The width set with :meth:`SetMinWidth` (``None``: twice the tolerance, see :meth:`GetEffectiveMinWidth`)."""
        return self._min_width

    def GetEffectiveMinWidth(self) -> float:  # noqa: N802
        """The width the extraction of image input uses: :meth:`SetMinWidth`, else twice the tolerance."""
        return 2.0 * self._tolerance_px if self._min_width is None else self._min_width

    def SetTolerancePx(self, tolerance_px: float) -> None:  # noqa: N802
        """For image input: the fidelity tolerance in pixels (default 0.5; ``--tolerance-px``).

        Parts and gaps up to twice as wide are removed before tracing (unless
        :meth:`SetMinWidth` says otherwise), further ones from a contour whose
        fit would keep an additional branch, and the size search aims at an
        RMS distance of half of it.  Greater than 0, at most 32.
        """
        self._set("_tolerance_px", check_tolerance_px(tolerance_px))

    def GetTolerancePx(self) -> float:  # noqa: N802
        return self._tolerance_px

    # -- results ---------------------------------------------------------------
    def GetResult(self):  # noqa: N802
        """The :class:`FitResult` of the last fit (curve and report), or ``None``."""
        return self._result

    # -- execution -------------------------------------------------------------
    def _extraction_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`~abff_vtk.extraction.extract_contours` for image input."""
        return dict(
            level=self._level,
            invert=self._invert,
            contours=self._contour_mode,
            min_area=self._min_area,
            holes=self._holes,
            min_width=self.GetEffectiveMinWidth(),
            channel=self._channel,
            label=self._label,
            mask_smoothing=self._mask_smoothing,
            num_points=self._num_points,
            spacing=self._point_spacing,
        )

    def _fit_polydata(self, data) -> tuple[Any, list[np.ndarray]]:
        contours = contours_from_polydata(data)
        # with the points' z, so that the fit checks they are planar and records the plane
        # (the outputs go back to it); z = 0 everywhere needs no record
        z = vtk_to_numpy(data.GetPoints().GetData())[:, 2]
        points = contours
        if np.any(z != 0.0):
            flat = _plane_of(z, contours)
            points = [np.column_stack([c, np.full(len(c), flat)]) for c in contours]
        fit = _fit_function()
        result = fit(points if len(points) > 1 else points[0], **self._fit_arguments())
        return result, contours

    def _fit_image(self, data) -> tuple[Any, list[np.ndarray]]:
        """An image's contours fitted as ``abff-vtk fit IMAGE --one-curve`` fits them."""
        from ..fitting.pictures import fit_picture_contour, fit_picture_curve

        found = _image_contours(data, **self._extraction_options())
        options = self._fit_options()
        for name in ("size", "tolerance", "max_size"):
            options.pop(name)
        # None: the picture's size search (without SetSize, or with SetSize("auto"))
        size = self._size if self._size_set and self._size != "auto" else None
        sizes = dict(size=size, tolerance=self._tolerance, max_size=self._max_size)
        if len(found) == 1:
            fitted = fit_picture_contour(
                found, 0, tolerance_px=self._tolerance_px, **sizes, **options
            )
        else:
            fitted = fit_picture_curve(found, tolerance_px=self._tolerance_px, **sizes, **options)
        return _in_vtk_frame(fitted.result), list(fitted.points)

    def _execute(self, inInfo, outInfo) -> None:
        data = vtkDataObject.GetData(inInfo[0], 0)
        if data is None:
            raise InputError("FitFilter has no input; connect a vtkPolyData or vtkImageData")
        if not isinstance(data, (vtkPolyData, vtkImageData)):
            raise InputError(
                f"FitFilter needs vtkPolyData or vtkImageData input, got {type(data).__name__}"
            )
        key = (
            data.__this__,  # the C++ object (a Python wrapper's id() changes when it is collected)
            data.GetMTime(),
            self._method,
            self._order,
            self._size,
            self._size_set,
            repr(self._strategy),
            self._seed,
            self._omega1,
            self._omega2,
            self._tolerance,
            self._max_size,
            self._channel,
            self._label,
            self._mask_smoothing,
            self._num_points,
            self._point_spacing,
            self._level,
            self._contour_mode,
            self._invert,
            self._min_area,
            self._holes,
            self._min_width,
            self._tolerance_px,
        )
        if key != self._cache_key or self._result is None:
            self._result = None
            self._cache_key = None
            if isinstance(data, vtkPolyData):
                result, contours = self._fit_polydata(data)
            else:
                result, contours = self._fit_image(data)
            self.fit_count += 1
            self._result, self._cache_key, self._points = result, key, contours
        report = getattr(self._result, "report", None)
        # the fit's own labels, as its report says; without a report (a fit run
        # without measuring) the branches are labelled as it would
        self._write_outputs(self._result.curve, outInfo, getattr(report, "branches", None))

    def _label_points(self):
        return self._points


def _plane_of(z: np.ndarray, contours: list[np.ndarray]) -> float:
    """The plane ``z = constant`` of a PolyData's points, by :func:`abff_vtk.fit`'s rule for
    ``(x, y, z)`` points (:data:`~abff_vtk.points.PLANAR_TOLERANCE` of the x-y extent, plus
    the rounding of ``z``); points off one plane are refused with its message."""
    from ..points import _Heights, _plane_z, _ulp

    heights = _Heights(float(z.min()), float(z.max()), float(np.max(np.abs(z))), _ulp(z))
    return _plane_z(contours, [heights], [])


def _in_vtk_frame(result):
    """``result`` with its curve's metadata saying that y is VTK's (it grows with ``j``, up)."""
    import dataclasses

    curve = result.curve
    metadata = {**curve.metadata, "y_axis": "up (VTK world: y grows with the image's j index)"}
    curve = ImplicitBSpline(curve.order, curve.knots_x, curve.knots_y, curve.coefficients, metadata)
    return dataclasses.replace(result, curve=curve)


def _image_contours(image: vtkImageData, **options):
    """The contours of a 2-D image in its world coordinates, via :mod:`abff_vtk.extraction`.

    VTK stores point ``(i, j)`` at ``origin + (i sx, j sy)``, x fastest, so the
    scalars reshaped to ``(ny, nx)`` have row ``j``; passing the image's
    origin and spacing makes the extractor return VTK's world coordinates.
    ``options`` are keyword arguments of
    :func:`~abff_vtk.extraction.extract_contours`; the result is its
    :class:`~abff_vtk.extraction.ExtractionResult` (with the field, for
    :func:`~abff_vtk.fitting.pictures.fit_picture_contour`).
    """
    from ..extraction import extract_contours

    scalars = image.GetPointData().GetScalars()
    if image.GetNumberOfPoints() == 0 or scalars is None:
        raise InputError("the input vtkImageData has no point scalars")
    nx, ny, nz = image.GetDimensions()
    if nz != 1 or nx < 2 or ny < 2:
        raise InputError(
            f"FitFilter needs a 2-D image (nx, ny, 1); got dimensions {(nx, ny, nz)} - "
            "extract a slice first"
        )
    components = scalars.GetNumberOfComponents()
    values = vtk_to_numpy(scalars).reshape(ny, nx, components)
    channel = options.pop("channel", None)
    if components == 1:
        values = values[:, :, 0]
    elif components > 4:
        raise InputError(
            f"FitFilter needs image scalars of 1 to 4 components (grey, grey + alpha, RGB, "
            f"RGBA), got {components}; extract one component first"
        )
    elif isinstance(channel, int):  # an index in VTK's order: that component alone
        if channel >= components:
            raise InputError(
                f"channel {channel} is out of range: the input's scalars have {components} "
                f"components (0..{components - 1}, in VTK's order: red, green, blue, alpha)"
            )
        values, channel = values[:, :, channel], None
    elif components >= 3:  # the extractor takes OpenCV's order: blue, green, red, alpha
        values = values[:, :, [2, 1, 0, 3][:components]]
    ox, oy, _ = image.GetOrigin()
    sx, sy, _ = image.GetSpacing()
    return extract_contours(
        values,
        pixel_spacing=(sx, sy),
        origin=(ox, oy),
        source="the input vtkImageData",
        channel=channel,
        **options,
    )


class CurveSource(_CurveOutputs):
    """A fitted curve (JSON file or object) as a VTK source: field image and polylines.

    Examples
    --------
    >>> from abff_vtk import ImplicitBSpline
    >>> from abff_vtk.interop import CurveSource
    >>> source = CurveSource()
    >>> source.SetCurve(ImplicitBSpline.from_function(
    ...     lambda x, y: (x - 0.5) ** 2 + (y - 0.5) ** 2 - 0.09, order=3, size=(8, 8)))
    >>> source.SetResolution(64)
    >>> source.Update()   # True: VTK 9.4+ returns whether the update succeeded
    True
    >>> source.GetOutputDataObject(0).GetDimensions()
    (64, 64, 1)
    >>> source.GetOutputDataObject(1).GetNumberOfCells()    # one closed branch
    1
    """

    def __init__(self) -> None:
        super().__init__(n_inputs=0)
        self._filename: str | None = None
        self._given: ImplicitBSpline | None = None
        self._read: tuple | None = None  # (file stamp, curve) of the last file read

    def SetFileName(self, filename) -> None:  # noqa: N802
        """Read the curve from this JSON file (replaces a curve set with ``SetCurve``)."""
        name = None if filename in (None, "") else os.fspath(filename)
        if name != self._filename or self._given is not None:
            self._filename, self._given = name, None
            self.Modified()

    def GetFileName(self) -> str | None:  # noqa: N802
        return self._filename

    def _load(self, filename: str) -> ImplicitBSpline:
        """The curve of the file, read again only when the file changed (size, time, inode)."""
        try:
            info = os.stat(filename)
            stamp = (filename, info.st_ino, info.st_size, info.st_mtime_ns)
        except OSError:
            stamp = None  # ImplicitBSpline.load says what is wrong
        if stamp is not None and self._read is not None and self._read[0] == stamp:
            return self._read[1]
        curve = ImplicitBSpline.load(filename)
        self._read = (stamp, curve) if stamp is not None else None
        return curve

    def SetCurve(self, curve) -> None:  # noqa: N802
        """Use this curve (anything :func:`~abff_vtk.interop.as_curve` accepts)."""
        curve = as_curve(curve)
        if curve is not self._given:
            self._given, self._filename = curve, None
            self.Modified()

    def _execute(self, inInfo, outInfo) -> None:
        if self._given is not None:
            curve = self._given
        elif self._filename is not None:
            curve = self._load(self._filename)
        else:
            raise InputError("CurveSource has neither a file name nor a curve")
        self._write_outputs(curve, outInfo)
