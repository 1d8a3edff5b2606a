"""Contour extraction: images and volume slices -> closed sub-pixel contours.

This package turns pictures into point lists for fitting: binary masks, grey and
colour images (PNG, JPEG, TIFF, BMP; 8- or 16-bit, with or without alpha, read
with OpenCV), label images, and slices of 3-D volumes (numpy arrays, ``.vti``,
``.mha``/``.mhd``, ``.nii``/``.nii.gz`` and DICOM folders, read with VTK).

How a contour is made
---------------------
1. The picture is reduced to one scalar field ``f`` (a channel, the grey
   conversion, a label mask) and a level ``L``; the *foreground* is ``f > L``
   (``f < L`` with ``invert=True``).  Pixels exactly at the level count as
   background.  Parts of the foreground and gaps in it at most ``min_width``
   pixels wide (default 1: one-pixel necks, spurs, cracks and diagonal
   touches) are removed by a grey opening and closing (:mod:`.simplify`);
   every other pixel keeps its value.
2. The field is padded by one pixel whose value mirrors the border pixel about
   the level, so an object that touches the image border closes exactly along
   the image edge (``x = -0.5``, ``x = width - 0.5``, and likewise in y; an
   object covering an image corner gets a half-pixel diagonal there).
3. **Topology** comes from OpenCV: ``cv2.findContours`` with ``RETR_TREE`` and
   ``CHAIN_APPROX_NONE`` on the thresholded, padded picture says which
   boundaries exist, which are holes, what encloses what.
4. **Geometry** comes from marching squares on the grey values: every point
   lies on a pixel-centre edge where ``f`` crosses ``L``, placed by linear
   interpolation (the same points as VTK's ``vtkFlyingEdges2D``).  Saddle cells
   join the foreground diagonally, which is OpenCV's 8-connectivity, so every
   OpenCV contour has exactly one marching-squares loop.
5. Binary masks (two distinct values) have no grey values to interpolate: their
   marching-squares outline runs through edge midpoints and follows the pixel
   staircase.  It is smoothed by ``mask_smoothing`` passes of Taubin's
   non-shrinking lambda|mu filter (lambda = 0.5, mu = -0.53) and then scaled
   about its centroid back to the area of the unsmoothed outline, so that small
   objects do not shrink.
6. Optional resampling to a number of points or a point spacing, uniformly in
   arc length along the closed polyline.

Bounded inputs
--------------
Pictures are read by :mod:`abff_vtk.io`, which refuses files that are not
regular files, too large or holding several images, and pictures of more than
``max_pixels`` pixels or ``max_voxels`` voxels, before decoding them (see its
notes).  Loops that collapse onto pixel centres (pixels exactly at the level)
are skipped with a reason (:class:`SkippedContour`); every contour returned is
a simple closed polygon (resampling to few points, an option, can make it cross
itself or others).

Coordinates
-----------
*Pixel* coordinates (the default): ``x`` is the column, ``y`` is the row, the
centre of pixel ``[row, col]`` is ``(col, row)`` and y points down (OpenCV's
convention).  *World* coordinates, when a pixel spacing or an origin is given
(the default for volume slices): ``x_world = ox + sx * x``, ``y_world = oy + sy * y``.
The module :mod:`.coordinates` is the only place where the two are converted
(:func:`pixel_to_world`, :func:`world_to_pixel`).

Contours are closed (the first point is not repeated) and oriented so that the
foreground lies to the left in ``(x, y)``: outer boundaries have a positive
shoelace area, holes a negative one (on screen, with y down, outer boundaries
run clockwise).

Modules
-------
:mod:`.field` (the scalar field and its level), :mod:`.marching` (marching
squares), :mod:`.outline` (cleaning, smoothing, resampling),
:mod:`.coordinates` (pixel <-> world), :mod:`.simplify` (thin parts and narrow
gaps removed before tracing), :mod:`.results` (:class:`Contour`,
:class:`SkippedContour`, :class:`ExtractionResult`), :mod:`.contours`
(:func:`extract_contours`: contours of an array with their hierarchy),
:mod:`.sources` (contours of a volume slice or a file), :mod:`.options` (the
command-line options).
"""

from .contours import DEFAULT_MIN_AREA_FRACTION, DEFAULT_MIN_AREA_PIXELS, extract_contours
from .coordinates import pixel_to_world, world_to_pixel
from .options import add_extraction_arguments, extraction_options
from .outline import MAX_MASK_SMOOTHING, MAX_NUM_POINTS, resample_contour
from .results import Contour, ExtractionResult, SkippedContour
from .simplify import DEFAULT_MIN_WIDTH, simplify_contour
from .sources import contours_from_file, extract_slice_contours

__all__ = [
    "Contour",
    "SkippedContour",
    "ExtractionResult",
    "DEFAULT_MIN_AREA_PIXELS",
    "DEFAULT_MIN_AREA_FRACTION",
    "MAX_NUM_POINTS",
    "MAX_MASK_SMOOTHING",
    "DEFAULT_MIN_WIDTH",
    "extract_contours",
    "extract_slice_contours",
    "contours_from_file",
    "resample_contour",
    "simplify_contour",
    "pixel_to_world",
    "world_to_pixel",
    "add_extraction_arguments",
    "extraction_options",
]
