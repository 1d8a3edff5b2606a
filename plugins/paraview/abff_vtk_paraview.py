"""ParaView plugin of abff-vtk: the ABFF curve-fitting filter and a curve reader.

Load it in ParaView with *Tools > Manage Plugins > Load New...* (choose this
file), or from ``pvpython`` with::

    from paraview.simple import LoadPlugin
    LoadPlugin("/path/to/abff_vtk_paraview.py", ns=globals())

abff-vtk must be importable by ParaView's own Python (for example
``pvpython -m pip install abff-vtk``, or ``PYTHONPATH`` pointing at an
environment of the same Python version that has it).

What it adds
------------
*ABFF Curve Fit* (filters menu, category ``abff-vtk``)
    Input: ``vtkPolyData`` contours (polylines, or ordered points) or a 2-D
    ``vtkImageData`` (contours extracted at an iso-level).  Output port 0
    *Field*: the fitted ``f`` as an image (``f``, ``grad``); output port 1
    *Curve*: the zero set as polylines labelled ``branch_id`` / ``additional``.
    *Resolution* is the samples of the field image as ``(rows, columns)``,
    that is ``(ny, nx)``: rows along ``y`` first, like *Size*.
*abff-vtk curve reader* (``.abff.json`` / ``.json``)
    A curve JSON file as the same two outputs.

The classes subclass :class:`abff_vtk.interop.FitFilter` and
:class:`abff_vtk.interop.CurveSource`; ParaView only sees the methods
decorated here (its decorators read the class's own ``__dict__``), so each
property has a thin setter that forwards to the toolkit's.  A rejected value
is reported through VTK's error mechanism and the previous value is kept.
"""

from paraview.util.vtkAlgorithm import smdomain, smhint, smproperty, smproxy

from abff_vtk.errors import AbffError
from abff_vtk.fitting import METHODS
from abff_vtk.interop import CurveSource, FitFilter

_OUTPUT_PORTS = """
<OutputPort name="Field" index="0" id="port0" />
<OutputPort name="Curve" index="1" id="port1" />
"""

_METHODS = (
    '<StringListDomain name="list">\n'
    + "".join(f'  <String value="{method}" />\n' for method in METHODS)
    + "</StringListDomain>\n"
)

_CONTOUR_MODES = """
<StringListDomain name="list">
  <String value="largest" />
  <String value="all" />
</StringListDomain>
"""

_ORDERS = """
<EnumerationDomain name="enum">
  <Entry value="3" text="3 (quadratic)" />
  <Entry value="4" text="4 (cubic)" />
</EnumerationDomain>
"""


def _guarded(algorithm, setter, *args) -> None:
    """Call a toolkit setter; report a rejected value as a VTK error, keep the old one."""
    try:
        setter(algorithm, *args)
    except AbffError as exc:
        algorithm._report_error(str(exc))


@smproxy.filter(name="ABFFCurveFit", label="ABFF Curve Fit")
@smhint.xml('<ShowInMenu category="abff-vtk" />')
@smproperty.xml(_OUTPUT_PORTS)
@smproperty.input(name="Input", port_index=0)
@smdomain.datatype(dataTypes=["vtkPolyData", "vtkImageData"], composite_data_supported=False)
class ABFFCurveFit(FitFilter):
    """Fit an additional-branch-free algebraic B-spline curve to the input contours."""

    def __init__(self):
        FitFilter.__init__(self)
        self._automatic_level = True
        self._iso_level = 0.5

    @smproperty.stringvector(name="Method", default_values="abff")
    @smdomain.xml(_METHODS)
    def SetMethod(self, method):  # noqa: N802
        _guarded(self, FitFilter.SetMethod, method)

    @smproperty.intvector(name="Order", default_values=3)
    @smdomain.xml(_ORDERS)
    def SetOrder(self, order):  # noqa: N802
        _guarded(self, FitFilter.SetOrder, int(order))

    @smproperty.intvector(name="Size", default_values=[17, 17])
    @smdomain.intrange(min=5, max=512)  # 2K - 1 for order 3; the filter checks the order
    def SetSize(self, rows, columns):  # noqa: N802
        _guarded(self, FitFilter.SetSize, int(rows), int(columns))

    @smproperty.stringvector(name="Strategy", default_values="")
    def SetStrategy(self, strategy):  # noqa: N802
        _guarded(self, FitFilter.SetStrategy, strategy or None)

    @smproperty.intvector(name="Seed", default_values=0)
    @smdomain.intrange(min=0)
    def SetSeed(self, seed):  # noqa: N802
        _guarded(self, FitFilter.SetSeed, int(seed))

    @smproperty.intvector(name="Resolution", default_values=[512, 512])
    @smdomain.intrange(min=2, max=8192)
    def SetResolution(self, rows, columns):  # noqa: N802
        _guarded(self, FitFilter.SetResolution, int(rows), int(columns))

    @smproperty.intvector(name="ExpectedBranches", default_values=1)
    @smdomain.intrange(min=0, max=100)
    def SetExpectedBranches(self, expected):  # noqa: N802
        _guarded(self, FitFilter.SetExpectedBranches, int(expected))

    @smproperty.intvector(name="AutomaticLevel", default_values=1)
    @smdomain.xml('<BooleanDomain name="bool" />')
    def SetAutomaticLevel(self, automatic):  # noqa: N802
        self._automatic_level = bool(automatic)
        self._apply_level()

    @smproperty.doublevector(name="Level", default_values=0.5)
    def SetIsoLevel(self, level):  # noqa: N802
        self._iso_level = float(level)
        self._apply_level()

    def _apply_level(self):
        level = None if self._automatic_level else self._iso_level
        _guarded(self, FitFilter.SetLevel, level)

    @smproperty.stringvector(name="Contours", default_values="largest")
    @smdomain.xml(_CONTOUR_MODES)
    def SetContours(self, mode):  # noqa: N802
        _guarded(self, FitFilter.SetContours, mode)


@smproxy.reader(
    name="ABFFCurveReader",
    label="abff-vtk curve reader",
    extensions="json",
    file_description="abff-vtk curve files",
)
@smproperty.xml(_OUTPUT_PORTS)
class ABFFCurveReader(CurveSource):
    """Read an abff-vtk curve JSON file as its field image and its polylines."""

    def __init__(self):
        CurveSource.__init__(self)

    @smproperty.stringvector(name="FileName")
    @smdomain.filelist()
    @smhint.filechooser(extensions="json", file_description="abff-vtk curve files")
    def SetFileName(self, name):  # noqa: N802
        _guarded(self, CurveSource.SetFileName, name)

    @smproperty.intvector(name="Resolution", default_values=[512, 512])
    @smdomain.intrange(min=2, max=8192)
    def SetResolution(self, rows, columns):  # noqa: N802
        _guarded(self, CurveSource.SetResolution, int(rows), int(columns))

    @smproperty.intvector(name="ExpectedBranches", default_values=1)
    @smdomain.intrange(min=0, max=100)
    def SetExpectedBranches(self, expected):  # noqa: N802
        _guarded(self, CurveSource.SetExpectedBranches, int(expected))
