"""ParaView plugin of abff-vtk: the ABFF curve-fitting filter and a curve reader.

Load it in ParaView with *Tools > Manage Plugins > Load New...* (choose this
file), or from ``pvpython`` with::

    from paraview.simple import LoadPlugin
    LoadPlugin("/path/to/abff_vtk_paraview.py", ns=globals())

It needs only ParaView's own VTK (``vtkmodules``, ``paraview``) and the
abff-vtk core with its numerical dependencies (numpy, scipy, numba, OpenCV):
nothing on its import path loads PyVista, so it works in ParaView releases
whose VTK is older than the one PyVista needs (ParaView 5.11 has VTK 9.2).
Install the core *without* a second VTK beside ParaView's: see
``docs/user/paraview.md`` (``pip install --no-deps --target DIR abff-vtk
numba llvmlite opencv-contrib-python-headless`` and ``PYTHONPATH=DIR``).

What it adds
------------
*ABFF Curve Fit* (filters menu, category ``abff-vtk``)
    Input: ``vtkPolyData`` contours (closed polylines, the 2-point lines of
    *Contour* or *Slice*, or ordered points) or a 2-D ``vtkImageData``
    (contours extracted at an iso-level, as ``abff-vtk fit IMAGE`` does).
    Output port 0 *Field*: the fitted ``f`` as an image (``f``, ``grad``);
    output port 1 *Curve*: the zero set as polylines labelled ``branch_id`` /
    ``additional`` / ``closed``.  The properties are the options of
    ``abff-vtk fit`` with the same defaults (*AutoSize* on: the grid is
    searched, for points too).  *Resolution* is the samples of the field
    image as ``(rows, columns)``, that is ``(ny, nx)``: rows along ``y``
    first, like *Size*.
*abff-vtk curve reader* (``.abff.json`` / ``.json``)
    A curve JSON file as the same two outputs.

The classes subclass :class:`abff_vtk.interop.FitFilter` and
:class:`abff_vtk.interop.CurveSource`; ParaView only sees the methods
decorated here (its decorators read the class's own ``__dict__``), so each
property has a thin setter that forwards to the toolkit's.  A rejected value
(``Order = 7``) is reported through VTK's error mechanism at once, and the
filter then fails with that message, producing nothing, until the property
is given an accepted value: the panel never shows a value the output was not
made with.
"""

from xml.sax.saxutils import escape

from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy

from abff_vtk.errors import AbffError
from abff_vtk.fitting import METHODS
from abff_vtk.fitting.pictures import DEFAULT_TOLERANCE_PX
from abff_vtk.fitting.strategy import STRATEGIES, get_strategy
from abff_vtk.interop import CurveSource, FitFilter

_OUTPUT_PORTS = """
<OutputPort name="Field" index="0" id="port0" />
<OutputPort name="Curve" index="1" id="port1" />
"""

#: The strategy a fit uses when none is given (``abff-vtk fit`` without ``--strategy``).
DEFAULT_STRATEGY = get_strategy(None).name


def _strings(*values):
    return (
        '<StringListDomain name="list">\n'
        + "".join(f'  <String value="{value}" />\n' for value in values)
        + "</StringListDomain>\n"
    )


def _entries(*entries):
    return (
        '<EnumerationDomain name="enum">\n'
        + "".join(f'  <Entry value="{value}" text="{text}" />\n' for value, text in entries)
        + "</EnumerationDomain>\n"
    )


_BOOLEAN = '<BooleanDomain name="bool" />'


def _doc(text):
    """A property's tooltip (``<Documentation>``, nested like a domain)."""
    return smdomain.xml(f"<Documentation>{escape(' '.join(text.split()))}</Documentation>")


def _shown_when(prop, value):
    """Show a property in the panel only while ``prop`` has ``value``."""
    return smhint.xml(
        f'<PropertyWidgetDecorator type="GenericDecorator" mode="visibility" '
        f'property="{prop}" value="{value}" />'
    )


def _guarded(algorithm, prop, setter, *args) -> None:
    """Call a toolkit setter; a rejected value is reported and blocks the filter until fixed."""
    try:
        setter(algorithm, *args)
    except AbffError as exc:
        algorithm._rejected[prop] = f"{prop}: {exc}"
        algorithm._report_error(algorithm._rejected[prop])
        algorithm.Modified()
    else:
        if algorithm._rejected.pop(prop, None) is not None:
            algorithm.Modified()


def _optional(value, unset):
    """``None`` for a property's "not set" value (``0`` or a negative number)."""
    return None if value <= unset else value


class _Rejections:
    """Mix-in: the properties whose last value was rejected make ``RequestData`` fail."""

    def _reject_run(self):
        if not self._rejected:
            return False
        self.execution_count += 1
        self._report_error(
            "; ".join(self._rejected.values())
            + " - nothing is computed until these properties have accepted values"
        )
        return True


@smproxy.filter(name="ABFFCurveFit", label="ABFF Curve Fit")
@smhint.xml('<ShowInMenu category="abff-vtk" />')
@smproperty.xml(_OUTPUT_PORTS)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData", "vtkImageData"], composite_data_supported=False)
class ABFFCurveFit(_Rejections, FitFilter):
    """Fit an additional-branch-free algebraic B-spline curve to the input contours."""

    def __init__(self):
        FitFilter.__init__(self)
        self._rejected = {}
        self._automatic_level = True
        self._iso_level = 0.5
        self._auto_size = True
        self._size_pair = (17, 17)
        self._size_pushed = False  # SetSize not yet called: FitFilter's default
        self._apply_size()

    def RequestData(self, request, inInfo, outInfo):  # noqa: N802
        if self._reject_run():
            return 0
        return FitFilter.RequestData(self, request, inInfo, outInfo)

    # -- fitting (abff-vtk fit --method --order --size --max-size --tolerance ...)
    @smproperty.stringvector(name="Method", default_values="abff")
    @smdomain.xml(_strings(*METHODS))
    @_doc("abff: additional-branch-free fit (default); af, dff: the methods it starts from.")
    def SetMethod(self, method):  # noqa: N802
        _guarded(self, "Method", FitFilter.SetMethod, method)

    @smproperty.intvector(name="Order", default_values=3)
    @smdomain.xml(_entries((3, "3"), (4, "4")))
    @_doc("B-spline order K: 3 (quadratic, default) or 4 (cubic).")
    def SetOrder(self, order):  # noqa: N802
        _guarded(self, "Order", FitFilter.SetOrder, int(order))

    @smproperty.intvector(name="AutoSize", default_values=1)
    @smdomain.xml(_BOOLEAN)
    @_doc(
        "Search the coefficient grid (size auto): for images up to one knot interval per "
        "4 pixels until the RMS distance is half of TolerancePx pixels; for contours up to "
        "MaxSize until Tolerance. Off: the grid is Size."
    )
    def SetAutoSize(self, auto):  # noqa: N802
        self._auto_size = bool(auto)
        self._apply_size()

    @smproperty.intvector(name="Size", default_values=[17, 17])
    @smdomain.intrange(min=5, max=1025)
    @_shown_when("AutoSize", 0)
    @_doc("Coefficient grid (rows m along y, columns n along x), at least 2K - 1 each.")
    def SetGridSize(self, rows, columns):  # noqa: N802
        self._size_pair = (int(rows), int(columns))
        self._apply_size()

    def _apply_size(self):
        size = ("auto",) if self._auto_size else self._size_pair
        _guarded(self, "Size", FitFilter.SetSize, *size)

    @smproperty.intvector(name="MaxSize", default_values=0)
    @smdomain.intrange(min=0, max=1025)
    @_shown_when("AutoSize", 1)
    @_doc(
        "With AutoSize: the largest m or n tried; 0: the default (images: one knot "
        "interval per 4 pixels of the contours' extent, at least 17; contours: 65)."
    )
    def SetMaxGridSize(self, max_size):  # noqa: N802
        _guarded(self, "MaxSize", FitFilter.SetMaxSize, _optional(int(max_size), 0))

    @smproperty.doublevector(name="Tolerance", default_values=0.0)
    @smdomain.doublerange(min=0.0)
    @_shown_when("AutoSize", 1)
    @_doc(
        "With AutoSize: the target RMS distance in world units; 0: the default (images: "
        "half of TolerancePx pixels; contours: 1e-3 of their extent)."
    )
    def SetSizeTolerance(self, tolerance):  # noqa: N802
        _guarded(self, "Tolerance", FitFilter.SetTolerance, _optional(float(tolerance), 0.0))

    @smproperty.stringvector(name="Strategy", default_values=DEFAULT_STRATEGY)
    @smdomain.xml(_strings(*STRATEGIES))
    @_doc(f"Method abff: the calibration strategy ({DEFAULT_STRATEGY} by default).")
    def SetStrategy(self, strategy):  # noqa: N802
        _guarded(self, "Strategy", FitFilter.SetStrategy, strategy or None)

    @smproperty.intvector(name="Seed", default_values=0)
    @smdomain.intrange(min=0)
    @_doc("Seed of the random choices.")
    def SetSeed(self, seed):  # noqa: N802
        _guarded(self, "Seed", FitFilter.SetSeed, int(seed))

    @smproperty.doublevector(name="Omega1", default_values=1e-4)
    @smdomain.doublerange(min=0.0)
    @_doc("Method af: the weight of the normal term.")
    def SetOmega1(self, omega1):  # noqa: N802
        _guarded(self, "Omega1", FitFilter.SetOmega1, float(omega1))

    @smproperty.doublevector(name="Omega2", default_values=1e-6)
    @smdomain.doublerange(min=0.0)
    @_doc("Method af: the weight of the thin-plate term.")
    def SetOmega2(self, omega2):  # noqa: N802
        _guarded(self, "Omega2", FitFilter.SetOmega2, float(omega2))

    @smproperty.intvector(name="Resolution", default_values=[512, 512])
    @smdomain.intrange(min=2, max=8192)
    @_doc("Samples of the Field output (rows ny, columns nx).")
    def SetResolution(self, rows, columns):  # noqa: N802
        _guarded(self, "Resolution", FitFilter.SetResolution, int(rows), int(columns))

    @smproperty.intvector(name="ExpectedBranches", default_values=1)
    @smdomain.intrange(min=0, max=100)
    @_doc("Used only when a fit has no branch report: the number of main branches.")
    def SetExpectedBranches(self, expected):  # noqa: N802
        _guarded(self, "ExpectedBranches", FitFilter.SetExpectedBranches, int(expected))

    # -- image extraction (abff-vtk fit IMAGE --level --invert --channel ...)
    @smproperty.intvector(name="AutomaticLevel", default_values=1)
    @smdomain.xml(_BOOLEAN)
    @_doc("Images: Otsu's threshold, or half-way for a binary mask. Off: Level.")
    def SetAutomaticLevel(self, automatic):  # noqa: N802
        self._automatic_level = bool(automatic)
        self._apply_level()

    @smproperty.doublevector(name="Level", default_values=0.5)
    @_shown_when("AutomaticLevel", 0)
    @_doc("Images: the iso-level (threshold) in image units.")
    def SetIsoLevel(self, level):  # noqa: N802
        self._iso_level = float(level)
        self._apply_level()

    def _apply_level(self):
        level = None if self._automatic_level else self._iso_level
        _guarded(self, "Level", FitFilter.SetLevel, level)

    @smproperty.intvector(name="Invert", default_values=-1)
    @smdomain.xml(
        _entries(
            (-1, "Automatic (the border is background)"),
            (0, "Objects above the level"),
            (1, "Objects below the level"),
        )
    )
    @_doc("Images: which side of the level is the objects.")
    def SetObjectSide(self, side):  # noqa: N802
        side = int(side)
        _guarded(self, "Invert", FitFilter.SetInvert, None if side < 0 else bool(side))

    @smproperty.stringvector(name="Channel", default_values="gray")
    @smdomain.xml(_strings("gray", "red", "green", "blue", "alpha", "luminance"))
    @_doc("Colour images: the component traced (gray: the luma of red, green, blue).")
    def SetImageChannel(self, channel):  # noqa: N802
        _guarded(self, "Channel", FitFilter.SetChannel, None if channel == "gray" else channel)

    @smproperty.intvector(name="Label", default_values=-1)
    @smdomain.intrange(min=-1)
    @_doc("Label images: trace the pixels equal to this label; -1: threshold at the level.")
    def SetImageLabel(self, label):  # noqa: N802
        label = int(label)
        _guarded(self, "Label", FitFilter.SetLabel, None if label < 0 else label)

    @smproperty.stringvector(name="Contours", default_values="largest")
    @smdomain.xml(_strings("largest", "all"))
    @_doc("Images: the largest object with its holes, or all objects (one curve).")
    def SetContours(self, mode):  # noqa: N802
        _guarded(self, "Contours", FitFilter.SetContours, mode)

    @smproperty.doublevector(name="MinArea", default_values=-1.0)
    @smdomain.doublerange(min=-1.0)
    @_doc(
        "Images: drop contours enclosing less area (world units squared); 0 keeps every "
        "contour; negative: the default (a few pixels, or a small part of the largest)."
    )
    def SetMinimumArea(self, area):  # noqa: N802
        area = float(area)
        _guarded(self, "MinArea", FitFilter.SetMinArea, None if area < 0 else area)

    @smproperty.intvector(name="Holes", default_values=1)
    @smdomain.xml(_BOOLEAN)
    @_doc("Images: keep the boundaries of holes.")
    def SetKeepHoles(self, holes):  # noqa: N802
        _guarded(self, "Holes", FitFilter.SetHoles, bool(holes))

    @smproperty.doublevector(name="TolerancePx", default_values=DEFAULT_TOLERANCE_PX)
    @smdomain.doublerange(min=0.0, max=32.0)
    @_doc(
        "Images: the fidelity tolerance in pixels: parts and gaps up to twice as wide are "
        "simplified away, and the size search aims at an RMS distance of half of it."
    )
    def SetTolerancePixels(self, tolerance):  # noqa: N802
        _guarded(self, "TolerancePx", FitFilter.SetTolerancePx, float(tolerance))

    @smproperty.doublevector(name="MinWidth", default_values=-1.0)
    @smdomain.doublerange(min=-1.0, max=64.0)
    @_doc(
        "Images: remove parts and gaps at most this many pixels wide before tracing; "
        "0 traces the image as it is; negative: twice TolerancePx."
    )
    def SetMinimumWidth(self, width):  # noqa: N802
        width = float(width)
        _guarded(self, "MinWidth", FitFilter.SetMinWidth, None if width < 0 else width)

    @smproperty.intvector(name="MaskSmoothing", default_values=20)
    @smdomain.intrange(min=0, max=500)
    @_doc("Images: Taubin smoothing passes on a binary mask's staircase.")
    def SetSmoothingPasses(self, passes):  # noqa: N802
        _guarded(self, "MaskSmoothing", FitFilter.SetMaskSmoothing, int(passes))

    @smproperty.intvector(name="NumPoints", default_values=0)
    @smdomain.intrange(min=0)
    @_doc("Images: resample each contour to this many points; 0: the traced points.")
    def SetResampleCount(self, count):  # noqa: N802
        _guarded(self, "NumPoints", FitFilter.SetNumPoints, _optional(int(count), 0))

    @smproperty.doublevector(name="PointSpacing", default_values=0.0)
    @smdomain.doublerange(min=0.0)
    @_doc("Images: resample each contour to points this far apart; 0: the traced points.")
    def SetResampleSpacing(self, spacing):  # noqa: N802
        _guarded(self, "PointSpacing", FitFilter.SetPointSpacing, _optional(float(spacing), 0.0))


@smproxy.reader(
    name="ABFFCurveReader",
    label="ABFF Curve Reader",
    extensions="json",
    file_description="abff-vtk curve files",
)
@smproperty.xml(_OUTPUT_PORTS)
class ABFFCurveReader(_Rejections, CurveSource):
    """Read an abff-vtk curve JSON file as its field image and its polylines."""

    def __init__(self):
        CurveSource.__init__(self)
        self._rejected = {}

    def RequestData(self, request, inInfo, outInfo):  # noqa: N802
        if self._reject_run():
            return 0
        return CurveSource.RequestData(self, request, inInfo, outInfo)

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="json", file_description="abff-vtk curve files")
    def SetFileName(self, name):  # noqa: N802
        _guarded(self, "FileName", CurveSource.SetFileName, name)

    @smproperty.intvector(name="Resolution", default_values=[512, 512])
    @smdomain.intrange(min=2, max=8192)
    def SetResolution(self, rows, columns):  # noqa: N802
        _guarded(self, "Resolution", CurveSource.SetResolution, int(rows), int(columns))

    @smproperty.intvector(name="ExpectedBranches", default_values=1)
    @smdomain.intrange(min=0, max=100)
    def SetExpectedBranches(self, expected):  # noqa: N802
        _guarded(self, "ExpectedBranches", CurveSource.SetExpectedBranches, int(expected))
